"""Preview strips of frames over masks, and the PNG writer the CLI uses."""

import numpy as np
from PIL import Image

from seex.envs.preview import preview_strip, write_preview


def test_preview_strip_layout():
    strip = preview_strip("toy_reach", "driving", steps=5, seed=0)
    assert strip.dtype == np.uint8 and strip.shape == (128, 5 * 64, 3)
    masks = strip[64:]
    assert set(np.unique(masks)) == {0, 255}
    assert 0.04 < (masks[..., 0] == 255).mean() < 0.09  # the toy agent: about 6 %
    frames = strip[:64].reshape(64, 5, 64, 3)
    assert not np.array_equal(frames[:, 0], frames[:, 4])


def test_write_preview_png(tmp_path):
    path = write_preview(tmp_path / "sub" / "strip.png", "quadruped_walk", "random", steps=3,
                         render="fast", scale=2)
    with Image.open(path) as image:
        assert image.format == "PNG" and image.size == (3 * 64 * 2, 2 * 64 * 2)
        pixels = np.asarray(image.convert("RGB"))
    assert pixels[128:].max() == 255 and pixels[:128].std() > 20
