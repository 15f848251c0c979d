"""Random shift: at most `pad` pixels, one offset per sequence, replicate borders."""

import torch

from seex.augment import augment_batch, random_shift


def _images(batch=3, time=4, size=16):
    generator = torch.Generator().manual_seed(0)
    return torch.randint(0, 256, (batch, time, size, size, 3), dtype=torch.uint8,
                         generator=generator)


def _offset(original, shifted, pad):
    """The (dy, dx) in [-pad, pad]² that maps original onto shifted inside the frame."""
    size = original.shape[1]
    for dy in range(-pad, pad + 1):
        for dx in range(-pad, pad + 1):
            a = original[:, max(dy, 0):size + min(dy, 0), max(dx, 0):size + min(dx, 0)]
            b = shifted[:, max(-dy, 0):size + min(-dy, 0), max(-dx, 0):size + min(-dx, 0)]
            if torch.equal(a, b):
                return dy, dx
    return None


def test_each_sequence_is_shifted_by_at_most_pad_with_one_offset():
    images = _images()
    shifted = random_shift(images, pad=4, generator=torch.Generator().manual_seed(1))
    assert shifted.shape == images.shape and shifted.dtype == torch.uint8
    offsets = set()
    for b in range(images.shape[0]):
        offset = _offset(images[b], shifted[b], 4)  # all T frames at once: one shared offset
        assert offset is not None
        offsets.add(offset)
    assert len(offsets) > 1  # offsets differ between sequences


def test_borders_replicate_the_edge():
    images = _images(batch=1, time=1)
    generator = torch.Generator().manual_seed(0)
    for _ in range(20):
        shifted = random_shift(images, pad=4, generator=generator)
        dy, dx = _offset(images[0], shifted[0], 4)
        if dy < 0:  # the content moved down by -dy: the top rows all repeat the first row
            top = shifted[0, 0, :1 - dy]
            assert (top == top[:1]).all()
            assert not (shifted[0, 0, :2 - dy] == top[:1]).all()  # ...and no more rows
            return
    raise AssertionError("no downward shift drawn in 20 tries")


def test_copies_repeat_the_other_keys():
    batch = {"image": _images(batch=2), "action": torch.arange(2.0)[:, None, None].expand(2, 4, 1)}
    out = augment_batch(batch, pad=4, copies=4, generator=torch.Generator().manual_seed(0))
    assert out["image"].shape[0] == 8 and out["action"][:4].eq(0).all() and out["action"][4:].eq(
        1).all()
    assert not torch.equal(out["image"][0], out["image"][1]) or not torch.equal(
        out["image"][1], out["image"][2])
