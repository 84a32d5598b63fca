"""A series reduced to what a plot can show: per pixel column its lowest and its highest sample.

A figure panel a few hundred pixels wide cannot show more than two values per pixel column (the
line's bottom and top there), so the series is cut into `columns` blocks of consecutive samples and
each block keeps its minimum and its maximum, in time order, plus the first and the last sample.
Drawn as a line this covers exactly the pixels the full series covers at that width, so a spike
(one bad frame, a settling ring) stays as tall as it is. A plain stride (every k-th sample) would
drop it, and block means (what the figures drew before) would flatten it to 1/k of its height: both
would make the data look quieter than it is. (docs/decisions.md, "Figures".)
"""

from __future__ import annotations

import numpy as np


def envelope(t, x, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) of at most 2·columns + 2 samples of the series (a subsequence of it, in order): the first
    and last sample and each block's minimum and maximum. A series of at most 2·columns samples is
    returned whole."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    columns = max(1, int(columns))
    if n <= 2 * columns:
        return t, x
    b = -(-n // columns)  # samples per block
    nb = -(-n // b)
    pad = nb * b - n
    # padding with the last sample repeats a value the series has: no block gains a new extreme
    blocks = (np.concatenate([x, np.full(pad, x[-1])]) if pad else x).reshape(nb, b)
    base = np.arange(nb) * b
    picks = np.concatenate([[0, n - 1], base + blocks.argmin(axis=1), base + blocks.argmax(axis=1)])
    idx = np.unique(np.minimum(picks, n - 1))  # sorted: each block's two extremes in time order
    return t[idx], x[idx]
