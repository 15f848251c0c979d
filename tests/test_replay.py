"""Replay: episodes on disk, uniform chunk sampling, truncation for resume, device moves."""

import numpy as np
import pytest
import torch

from seex.errors import SeexError
from seex.replay import Replay, pins, to_device


def _episode(length: int, marker: int, action_dim: int = 2) -> dict[str, np.ndarray]:
    image = np.full((length, 4, 4, 3), marker, np.uint8)
    image[:, 0, 0, 0] = np.arange(length) % 256  # step index inside the episode
    return {
        "image": image,
        "action": np.full((length, action_dim), marker, np.float32),
        "reward": np.arange(length, dtype=np.float32),
        "is_first": np.arange(length) == 0,
        "is_terminal": np.zeros(length, bool),
    }


def _fill(replay: Replay, episode: dict[str, np.ndarray]) -> None:
    for t in range(len(episode["image"])):
        replay.add_step({key: value[t] for key, value in episode.items()})
    replay.end_episode()


def test_chunks_are_consecutive_steps_of_one_episode(tmp_path):
    replay = Replay(tmp_path, length=5, seed=0)
    for marker, length in [(1, 7), (2, 30), (3, 5)]:
        _fill(replay, _episode(length, marker))
    batch = replay.sample(64)
    assert batch["image"].shape == (64, 5, 4, 4, 3) and str(batch["image"].dtype) == "torch.uint8"
    steps = batch["image"][:, :, 0, 0, 0].numpy().astype(int)
    assert (np.diff(steps, axis=1) == 1).all()  # consecutive
    markers = batch["image"][:, :, 1, 1, 0].numpy()
    assert (markers == markers[:, :1]).all()  # never across episodes
    assert batch["is_first"][:, 0].all() and (batch["action"][:, 0] == 0).all()
    assert not batch["is_first"][:, 1:].any()


def test_sampling_is_uniform_over_chunks(tmp_path):
    replay = Replay(None, length=5, seed=1)
    _fill(replay, _episode(6, 1))   # 2 chunks
    _fill(replay, _episode(23, 2))  # 19 chunks
    markers = replay.sample(20000)["image"][:, 0, 1, 1, 0].numpy()
    assert abs((markers == 1).mean() - 2 / 21) < 0.01


def test_episodes_survive_reopening_and_truncate(tmp_path):
    replay = Replay(tmp_path, length=3)
    for marker in range(4):
        _fill(replay, _episode(10, marker))
    replay.add_step({k: v[0] for k, v in _episode(10, 9).items()})  # in flight: lost
    again = Replay(tmp_path, length=3)
    assert again.episodes == 4 and again.steps == 40
    assert (again.episode(2)["image"][:, 1, 1, 0] == 2).all()
    again.truncate(2)
    assert again.episodes == 2 and again.steps == 20
    assert Replay(tmp_path, length=3).episodes == 2


def test_a_truncated_episode_is_set_aside_and_its_index_never_reused(tmp_path, capsys):
    replay = Replay(tmp_path, length=3)
    for marker in range(3):
        _fill(replay, _episode(10, marker))
    damaged = sorted(tmp_path.glob("*.npz"))[1]
    damaged.write_bytes(damaged.read_bytes()[:len(damaged.read_bytes()) // 2])  # cut mid-write
    again = Replay(tmp_path, length=3)
    warning = capsys.readouterr().err.strip()
    assert len(warning.splitlines()) == 1 and damaged.name in warning and "set aside" in warning
    assert damaged.with_name(damaged.name + ".damaged").is_file() and not damaged.exists()
    assert again.episodes == 2 and again.next_index == 3
    assert (again.episode(1)["image"][:, 1, 1, 0] == 2).all()  # the third, after the gap
    _fill(again, _episode(10, 7))
    assert (tmp_path / "000003-10.npz").is_file()
    again.truncate(3)  # resuming from a checkpoint taken after the third episode
    assert again.episodes == 2 and again.next_index == 3 and not (tmp_path / "000003-10.npz"
                                                                   ).exists()
    assert Replay(tmp_path, length=3).episodes == 2 and not capsys.readouterr().err


def test_sampling_before_data_raises():
    with pytest.raises(RuntimeError, match="no finished episode"):
        Replay(None, length=50).sample(1)


def _twins(seed: int = 3) -> tuple[Replay, Replay]:
    """Two replays holding the same episodes, with the same sampling seed."""
    twins = Replay(None, length=5, seed=seed), Replay(None, length=5, seed=seed)
    for replay in twins:
        for marker, length in [(1, 9), (2, 14)]:
            _fill(replay, _episode(length, marker))
    return twins


def test_pin_memory_request_gives_the_same_batch_and_draws():
    plain, pinned = _twins()
    for _ in range(2):  # the second draw checks that both consumed the generator alike
        a, b = plain.sample(6), pinned.sample(6, pin_memory=True)
        assert a.keys() == b.keys()
        for key in a:
            assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape
            np.testing.assert_array_equal(a[key].numpy(), b[key].numpy())
            assert b[key].is_pinned() == torch.cuda.is_available()  # pinned only with CUDA
            assert not a[key].is_pinned()


def test_cpu_batches_are_moved_by_nothing():
    batch = _twins()[0].sample(4)
    moved = to_device(batch, "cpu")
    assert moved is batch and all(moved[k] is batch[k] for k in batch)
    assert to_device(batch, torch.device("cpu")) is batch


def test_pinned_path_only_for_a_cuda_device_with_cuda_present(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert pins("cuda") and pins(torch.device("cuda:0"))
    assert not pins("cpu") and not pins(torch.device("cpu")) and not pins("meta")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert not pins("cuda")
    batch = _twins()[0].sample(2)
    assert to_device(batch, "cuda") is batch  # nothing to copy to: left for the agent to refuse


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_pinned_batches_reach_the_gpu_unchanged():
    plain, pinned = _twins()
    expected = plain.sample(6)
    moved = to_device(pinned.sample(6, pin_memory=True), "cuda")
    torch.cuda.synchronize()
    for key, value in expected.items():
        assert moved[key].device.type == "cuda"
        torch.testing.assert_close(moved[key].cpu(), value, rtol=0, atol=0)


# ------------------------------------------------------------------------------ capacity
def _markers(replay: Replay) -> list[int]:
    return [int(replay.episode(i)["image"][0, 1, 1, 0]) for i in range(replay.episodes)]


def test_a_capacity_evicts_the_oldest_whole_episodes_first(tmp_path):
    replay = Replay(tmp_path, length=3, capacity=25)
    stores = []
    for marker, length in [(0, 7), (1, 12), (2, 5), (3, 9)]:
        _fill(replay, _episode(length, marker))
        stores.append({key: id(array) for key, array in replay._store.items()})
    # 7 + 12 + 5 = 24 fit; the fourth (9) needs the first (7) and second (12) gone
    assert _markers(replay) == [2, 3] and replay.steps == 14 and replay.evicted == 2
    assert replay.episode(1)["image"][:, 0, 0, 0].tolist() == list(range(9))  # wrapped, whole
    assert all(store == stores[0] for store in stores)  # allocated once
    assert replay.nbytes == 25 * (4 * 4 * 3 + 2 * 4 + 4 + 1 + 1)
    assert len(list(tmp_path.glob("*.npz"))) == 4  # every episode stays on disk
    batch = replay.sample(2000)
    markers = batch["image"][:, :, 1, 1, 0].numpy()
    assert set(markers.ravel()) == {2, 3} and (markers == markers[:, :1]).all()
    steps = batch["image"][:, :, 0, 0, 0].numpy().astype(int)
    assert (np.diff(steps, axis=1) == 1).all()  # consecutive across the store's end too


def test_an_episode_longer_than_the_capacity_is_refused():
    with pytest.raises(SeexError, match=r"episode of 30 steps does not fit in replay.capacity="
                                        r"20 steps; give replay.capacity of at least 30"):
        _fill(Replay(None, length=3, capacity=20), _episode(30, 1))
    with pytest.raises(SeexError, match="shorter than one sampled chunk"):
        Replay(None, length=8, capacity=5)


def test_reopening_with_a_capacity_loads_what_the_run_held(tmp_path):
    replay = Replay(tmp_path, length=3, capacity=25, seed=4)
    for marker, length in [(0, 7), (1, 12), (2, 5), (3, 9), (4, 6)]:
        _fill(replay, _episode(length, marker))
    again = Replay(tmp_path, length=3, capacity=25, seed=4)
    assert _markers(again) == _markers(replay) == [2, 3, 4] and again.next_index == 5
    assert again.evicted == 2 and again.nbytes == replay.nbytes
    drawn = again.sample(64)
    for key, value in replay.sample(64).items():  # the same draws from the same episodes
        np.testing.assert_array_equal(value.numpy(), drawn[key].numpy())
    # a resume from a checkpoint taken after episode 3: the episodes it held come back
    resumed = Replay(tmp_path, length=3, capacity=25, episodes=4)
    assert _markers(resumed) == [2, 3] and resumed.next_index == 4  # as the run held then
    assert not (tmp_path / "000004-6.npz").exists()
    replay.truncate(3)  # the same from a replay in memory: the evicted episode 1 reloaded
    assert _markers(replay) == [0, 1, 2] and replay.steps == 24 and replay.next_index == 3
