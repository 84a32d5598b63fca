"""report.html as a customer sees it: the shipped 8-step and staircase procedures run on the simulated
station, their reports rendered by headless Chromium on a 1280 px page.

On the screenshot every figure is found by its border; each must be shown at its PNG's own size (so a
figure's text is as large on screen as it was drawn: at least 10 px), span most of the page, and the
verdict figure (observed against expected) must come first and be the largest. In the rendered DOM
each figure has one caption, and every sentence of the summary appears once in the whole page.
"""

from __future__ import annotations

import base64
import concurrent.futures
import html.parser
import re
from pathlib import Path

import chromium
import numpy as np
import pytest

from tiltlab.engine.app import session

REPO = Path(__file__).resolve().parents[2]
BORDER = (0x6A, 0x6A, 0x6B)  # img.plot's border colour in reports/render/html.py
PAGE = 1280


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    runs = {}
    for name, seed in (("paper-triaxial-8step", 0), ("resolution-staircase", 3)):
        res = session.start(str(REPO / "procedures" / f"{name}.yaml"), out=str(out), seed=seed)
        assert res.status == "completed", res.reason
        runs[name] = Path(res.run_dir)
    return runs


class _Dom(html.parser.HTMLParser):
    """The rendered DOM's text, the summary's list items, the figures with their captions and images."""

    def __init__(self):
        super().__init__()
        self.text, self.summary, self.figures = [], [], []
        self._stack, self._li, self._cap = [], None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self._stack.append((tag, a.get("id")))
        if tag == "figure":
            self.figures.append({"id": a.get("id"), "captions": [], "img": None})
        elif tag == "img" and self.figures and "plot" in (a.get("class") or ""):
            self.figures[-1]["img"] = a
        elif tag == "figcaption":
            self._cap = []
        elif tag == "li" and any(i == "summary" for _, i in self._stack):
            self._li = []

    def handle_endtag(self, tag):
        while self._stack:
            t, _ = self._stack.pop()
            if t == tag:
                break
        if tag == "figcaption" and self._cap is not None:
            self.figures[-1]["captions"].append(" ".join("".join(self._cap).split()))
            self._cap = None
        elif tag == "li" and self._li is not None:
            self.summary.append(" ".join("".join(self._li).split()))
            self._li = None

    def handle_data(self, data):
        if any(t in ("style", "title") for t, _ in self._stack):
            return
        self.text.append(data)
        if self._cap is not None:
            self._cap.append(data)
        if self._li is not None:
            self._li.append(data)


def _sentences(line: str) -> list[str]:
    """A summary line's sentences (a full stop, then a space and a capital or a digit)."""
    return [s.strip() for s in re.split(r"(?<=[.!?])\s+(?=[A-Z0-9])", line) if s.strip()]


def _plot_boxes(px: np.ndarray) -> list[tuple[int, int, int, int]]:
    """(x0, y0, x1, y1) of each rectangle drawn in the plots' border colour, top to bottom."""
    mask = np.all(px[..., :3] == np.array(BORDER, dtype=px.dtype), axis=-1)
    runs: dict[tuple[int, int], list[int]] = {}
    for y in np.nonzero(mask.sum(axis=1) > 60)[0]:
        edges = np.diff(np.concatenate(([0], mask[y].astype(np.int8), [0])))
        for x0, x1 in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
            if x1 - x0 > 60:
                runs.setdefault((int(x0), int(x1)), []).append(int(y))
    boxes = []
    for (x0, x1), ys in runs.items():
        ys = sorted(ys)
        boxes += [(x0, top, x1, bottom) for top, bottom in zip(ys[0::2], ys[1::2]) if bottom - top > 60]
    return sorted(boxes, key=lambda b: (b[1], b[0]))


def _png_size(src: str) -> tuple[int, int]:
    return chromium.png_size(base64.b64decode(src.split(",", 1)[1]))


@pytest.mark.parametrize("name", ["paper-triaxial-8step", "resolution-staircase"])
def test_the_rendered_report_has_readable_figures_and_says_each_thing_once(reports, name, tmp_path):
    exe = chromium.require()
    page = reports[name] / "report.html"
    # The DOM and the screenshot come from two Chromium processes started side by side (their own
    # profiles): each one's start-up is mostly waiting, so the pair takes little more than one.
    shot = tmp_path / "shot.png"
    height = 18000 if name == "resolution-staircase" else 9000
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        dom_text = pool.submit(chromium.dump_dom, exe, page, tmp_path / "profile-dom")
        shot_proc = pool.submit(chromium.screenshot, exe, page, shot, tmp_path / "profile", width=PAGE, height=height)
        dom_text, proc = dom_text.result(), shot_proc.result()
    dom = _Dom()
    dom.feed(dom_text)
    figures = [f for f in dom.figures if f["img"] is not None]
    assert figures, "no figure rendered"

    # each figure: one caption, its own; its text drawn at >= 10 px of the PNG
    for f in figures:
        assert len(f["captions"]) == 1 and f["captions"][0], f["id"]
        assert float(f["img"]["data-min-text-px"]) >= 10.0, (f["id"], f["img"]["data-min-text-px"])
    captions = [f["captions"][0] for f in figures]
    assert len(set(captions)) == len(captions), "a caption repeated"

    # the summary: the per-axis results first, and every sentence of it once in the page
    text = " ".join(" ".join(dom.text).split())
    assert dom.summary[0].startswith(("x:", "y:", "z:"))
    for line in dom.summary:
        for sentence in _sentences(line):
            assert text.count(sentence) == 1, (sentence, text.count(sentence))

    # the screenshot at 1280 px: every figure at its own size (not scaled down), wide on the page
    assert shot.exists(), proc.stderr[-2000:]
    assert [ln for ln in proc.stderr.splitlines() if ":CONSOLE" in ln] == []
    px = chromium.pixels(shot)
    boxes = _plot_boxes(px)
    assert len(boxes) == len(figures), (boxes, [f["id"] for f in figures])
    for (x0, y0, x1, y1), f in zip(boxes, figures):  # page order is the DOM's order
        w, h = _png_size(f["img"]["src"])
        assert abs((x1 - x0 - 1) - w) <= 3 and abs((y1 - y0 - 1) - h) <= 3, (f["id"], (x1 - x0, y1 - y0), (w, h))
        assert x1 - x0 >= 0.85 * (PAGE - 100), f["id"]  # the page's column, not a thumbnail
    if name == "resolution-staircase":  # the verdict figure: first, and the largest
        assert figures[0]["id"] == "plot-increments"
        areas = [(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in boxes]
        assert areas[0] >= max(a for a, f in zip(areas, figures) if not f["id"].startswith("plot-region"))
    else:  # nothing in the 8-step could test the criterion: said where the figure would be, then the rest
        assert "plot-increments" not in [f["id"] for f in figures]
        assert text.index("The expected-against-observed figure is not drawn") < text.index("The criterion")


def test_the_markdown_report_says_each_summary_sentence_once(reports):
    for run in reports.values():
        md = (run / "report.md").read_text(encoding="utf-8")
        summary = md.split("## Summary", 1)[1].split("\n## ", 1)[0]
        lines = [ln[2:] for ln in summary.splitlines() if ln.startswith("- ")]
        flat = " ".join(md.split())
        assert lines and lines[0].startswith(("x:", "y:", "z:"))
        for ln in lines:
            for sentence in _sentences(ln):
                assert flat.count(sentence) == 1, sentence
