"""Checkpoints: atomic, weights-only, last two kept, corrupted ones skipped with a warning."""

import numpy as np
import pytest
import torch

from seex.errors import SeexError
from seex.run import checkpoint


def test_round_trip_keeps_tensors_numbers_and_rng_states(tmp_path):
    rng = np.random.default_rng(3)
    data = {"agent": {"w": torch.arange(4.0)}, "counters": {"frame": 10},
            "rng": {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}}
    loaded = checkpoint.load(checkpoint.save(data, tmp_path / "a.pt"))
    assert torch.equal(loaded["agent"]["w"], data["agent"]["w"])
    restored = np.random.default_rng()
    restored.bit_generator.state = loaded["rng"]["numpy"]
    assert restored.random() == rng.random()


def test_keeps_the_last_two_and_falls_back_past_a_corrupted_one(tmp_path, capsys):
    for frame in (100, 200, 300):
        checkpoint.save_checkpoint({"counters": {"frame": frame}}, tmp_path, frame)
    assert [p.name for p in checkpoint.checkpoints(tmp_path)] == ["ckpt_300.pt", "ckpt_200.pt"]
    (tmp_path / "ckpt_300.pt").write_bytes(b"\x80\x02truncated")
    assert checkpoint.latest_checkpoint(tmp_path)["counters"]["frame"] == 200
    assert "ckpt_300.pt" in capsys.readouterr().err
    (tmp_path / "ckpt_200.pt").write_bytes(b"")
    with pytest.raises(SeexError, match="no checkpoint"):
        checkpoint.latest_checkpoint(tmp_path)


class Foreign:
    """An arbitrary Python object: must never be unpickled from a checkpoint."""


def test_pickled_objects_are_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": checkpoint.FORMAT, "x": Foreign()}, path)
    with pytest.raises(SeexError, match="corrupted"):
        checkpoint.load(path)
    with pytest.raises(SeexError, match="no such file"):
        checkpoint.load(tmp_path / "missing.pt")
