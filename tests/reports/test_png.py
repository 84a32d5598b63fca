"""reports/render/png.py: the figures' PNGs decode, in Pillow, to exactly the pixels that were encoded, with
the dpi Pillow itself would have written; and a figure's PNG holds its Agg canvas's pixels."""

import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from tiltlab.reports.render.png import encode_rgb


def decoded(data: bytes) -> tuple[np.ndarray, dict]:
    im = Image.open(io.BytesIO(data))
    assert im.format == "PNG" and im.mode == "RGB"
    im.load()  # a bad CRC or a short IDAT raises here
    return np.asarray(im), im.info


shapes = st.tuples(st.integers(1, 40), st.integers(1, 40), st.just(3))
# flat colour with a few lines, as figures are, and noise, where every filter byte differs
images = st.one_of(
    arrays(np.uint8, shapes),
    arrays(np.uint8, shapes, elements=st.sampled_from([0, 1, 127, 128, 254, 255])),
)


@settings(max_examples=300, deadline=None)
@given(images, st.sampled_from([None, 72.0, 100.0, 150.5]), st.integers(0, 9))
def test_a_png_decodes_to_the_pixels_it_was_given(rgb, dpi, level):
    px, info = decoded(encode_rgb(rgb, dpi, level=level))
    assert px.shape == rgb.shape and np.array_equal(px, rgb)
    if dpi is None:
        assert "dpi" not in info
    else:  # what Pillow reads back from a file it wrote itself with this dpi
        ref = io.BytesIO()
        Image.fromarray(rgb, "RGB").save(ref, format="png", dpi=(dpi, dpi))
        assert info["dpi"] == Image.open(ref).info["dpi"]


@settings(max_examples=50, deadline=None)
@given(arrays(np.uint8, st.tuples(st.integers(1, 30), st.integers(1, 30), st.just(4))))
def test_a_strided_view_is_encoded_as_its_values(rgba):
    rgb = rgba[..., :3]  # what canvas.png passes: the canvas without its alpha, not contiguous
    assert np.array_equal(decoded(encode_rgb(rgb))[0], rgb)


@pytest.mark.parametrize("bad", [np.zeros((2, 2, 3), np.float64), np.zeros((2, 2, 4), np.uint8),
                                 np.zeros((2, 2), np.uint8), np.zeros((0, 2, 3), np.uint8)])
def test_what_is_not_an_rgb_image_is_refused(bad):
    with pytest.raises(ValueError, match="RGB image"):
        encode_rgb(bad)


def test_a_figure_png_holds_its_canvas_pixels():
    import base64

    from tiltlab.reports.render import canvas

    fig = canvas.new_figure((3.0, 2.0))
    ax = fig.subplots()
    ax.plot([0, 1, 2], [0, 1, 0], label="a line")
    ax.set_title("µg, Δ, −")
    ax.legend()
    data = base64.b64decode(canvas.png(fig))
    pixels = np.asarray(fig.canvas.buffer_rgba())
    px, info = decoded(data)
    assert np.array_equal(px, pixels[..., :3]) and (pixels[..., 3] == 255).all()  # opaque: nothing dropped
    assert px.shape[:2] == (200, 300) and round(info["dpi"][0]) == canvas.DPI
