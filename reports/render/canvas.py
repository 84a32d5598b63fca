"""One report figure drawn in the reports' style: a matplotlib Figure on its own Agg canvas (the object
API, never pyplot), its PNG as base64 text, the smallest text it shows, and `draw(job)`, which runs one
planned figure and turns a failure into a note (docs/decisions.md, "Figures").

matplotlib is imported inside the functions: a process that only plans figures, or sends them to the
figure pool (figure_pool.py), never loads it.
"""

from __future__ import annotations

import base64
import gc

import numpy as np

from tiltlab.reports.render.png import encode_rgb

# Sized for a 1280 px page: the report's column is 1168 CSS px (html.py), a figure 11.5 in at 100 dpi is
# 1150 px and is shown at that size, unscaled, so a font of F pt is F·100/72 px on screen; 8 pt is the
# smallest text (11 px: legends and labels ≥ 10 px).
DPI = 100
PAGE_IN = 11.5
MIN_PT = 8.0
RC = {"font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 9, "ytick.labelsize": 9,
      "legend.fontsize": 9, "figure.dpi": DPI, "savefig.dpi": DPI}


def new_figure(figsize, *, dpi: float = DPI, layout=None):
    """A matplotlib Figure on its own Agg canvas: the object API, never pyplot (pyplot's import alone
    was a quarter of `tiltlab run`, and its global figure registry only keeps figures alive)."""
    from matplotlib.backends import backend_agg  # start-up: matplotlib only to draw
    from matplotlib.figure import Figure  # start-up: matplotlib only to draw

    fig = Figure(figsize=figsize, dpi=dpi, layout=layout)
    backend_agg.FigureCanvasAgg(fig)
    return fig


def rc_context(rc=None):
    """The reports' style (RC) for the figures drawn inside it; matplotlib's rc_context, without pyplot."""
    import matplotlib  # start-up: matplotlib only to draw

    return matplotlib.rc_context(RC if rc is None else rc)


_font_px: list[float] = []  # the smallest text of the last figure drawn, in px (for draw's record)


def min_font_px(fig) -> float:
    """The smallest visible text of a figure in pixels of its PNG (= CSS px, shown unscaled)."""
    from matplotlib.text import Text  # start-up: matplotlib only to draw

    sizes = [t.get_fontsize() for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]
    return min(sizes) * fig.dpi / 72.0 if sizes else float("inf")


def png(fig) -> str:
    """The figure as PNG: drawn on its Agg canvas, then encoded as RGB (reports/render/png.py). Every figure is
    opaque (a white face), so the alpha channel savefig writes is 255 everywhere: without it, and with
    one filter for every row instead of Pillow's search among five, the 8-step's figures take as many
    bytes as savefig's RGBA at level 6, in a third of the time Pillow took at level 1; the pixels are
    the same (docs/decisions.md, "Figures")."""
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    data = encode_rgb(rgba[..., :3], fig.dpi)
    # measured after the draw: the ticks exist then (before it findobj would build them all a second time)
    # and their labels carry their text, so they count too
    _font_px[:] = [min_font_px(fig)]
    return base64.b64encode(data).decode("ascii")


def draw(job):
    """One figure drawn in the reports' style: (value, smallest text in px or None, note or None); a
    figure that fails becomes a note, never a broken report."""
    _font_px[:] = []
    try:
        with rc_context():
            out = job.fn(*job.args)
    except Exception as e:  # noqa: BLE001 — a figure must never take the report down with it
        return None, None, f"figure {job.name} could not be drawn: {type(e).__name__}: {e}"
    finally:
        # a figure is a web of cycles (figure, axes, artists, canvas) that only a full collection frees:
        # freed now, the next figure reuses its memory instead of the process growing by each one
        gc.collect()
    return out, (_font_px[0] if _font_px else None), None
