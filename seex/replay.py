"""Episode replay: whole episodes on disk as they complete, compactly in memory, uniform chunks.

Layout on disk: ``<directory>/<index:06d>-<length>.npz``, one file per finished episode, written
atomically (:func:`seex.files.write_atomic`) so that a killed process leaves either the whole
episode or nothing. Re-opening the directory loads every episode in index order, which is how a
resumed run gets its data back; a file that cannot be read (damaged by something else than seex,
a failing disk, a copy cut short) is set aside as ``<name>.damaged`` with a warning, and the
others are loaded. Episode indices are never reused, so a set-aside episode leaves a gap.

In memory, all steps of all episodes live in one contiguous array per key (grown by doubling),
so sampling ``B`` chunks of length ``T`` is a single fancy-indexing gather, not a loop over the
batch. Images stay ``uint8``. For a CUDA agent the gather writes straight into pinned (page-locked)
host memory (``sample(..., pin_memory=True)``) and :func:`to_device` copies it with
``non_blocking=True``; on a CPU the batch is the plain gather, as before.

Step convention (DreamerV2, see docs/interfaces.md): step ``t`` holds ``o_t``, the action that
led to it (``a_{t-1}``, zeros at the first step), the reward received with it and flags.
"""

from __future__ import annotations

import io
import re
import sys
from bisect import bisect_left
from pathlib import Path

import numpy as np
import torch

from seex.files import write_atomic

#: Keys every stored step has; extra keys (e.g. a skill) are stored if present in every step.
CORE_KEYS = ("image", "action", "reward", "is_first", "is_terminal")
SEED_KEY = "episode_seed"  # stored beside an episode's steps, never part of a batch
_FILE = re.compile(r"^(\d{6})-(\d+)\.npz$")


class Replay:
    """Whole-episode replay with uniform sampling of fixed-length chunks.

    Args:
        directory: where finished episodes are written (created if missing); ``None`` keeps
            episodes in memory only.
        length: chunk length ``T`` of sampled sequences.
        seed: seed of the sampling generator.
    """

    def __init__(self, directory: str | Path | None, length: int, seed: int = 0):
        self.directory = Path(directory) if directory is not None else None
        self.length = int(length)
        self.rng = np.random.default_rng(seed)
        self._store: dict[str, np.ndarray] = {}
        self._size = 0  # steps stored
        self._starts: list[int] = []  # first step index of each episode
        self._lengths: list[int] = []
        self._indices: list[int] = []  # file index of each episode (increasing)
        self.next_index = 0  # the index of the next episode written (and the files' watermark)
        self._current: dict[int, dict[str, list]] = {}  # episodes in flight, per worker
        if self.directory is not None:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._load_directory()

    # ----------------------------------------------------------------------------- writing
    def add_step(self, step: dict[str, np.ndarray], worker: int = 0) -> None:
        """Append one step to ``worker``'s episode in flight (``is_first`` starts a new one)."""
        current = self._current.setdefault(worker, {})
        if step["is_first"] and current:
            current.clear()  # an unfinished episode is discarded, as after a crash
        for key, value in step.items():
            current.setdefault(key, []).append(np.asarray(value))

    def end_episode(self, worker: int = 0, seed: int | None = None) -> None:
        """Finish ``worker``'s episode in flight: store it in memory and write it to disk.

        ``seed`` (the seed its environment was reset with) is written beside the steps as
        ``episode_seed``, so analyses can re-run the episode (it is not part of batches).
        """
        current = self._current.pop(worker, {})
        if not current:
            return
        episode = {key: np.stack(values) for key, values in current.items()}
        self.add_episode(episode, write=True, seed=seed)

    def add_episode(self, episode: dict[str, np.ndarray], write: bool = False,
                    seed: int | None = None) -> None:
        """Add a whole episode (arrays with a leading time axis)."""
        lengths = {key: len(value) for key, value in episode.items()}
        n = lengths["image"]
        if len(set(lengths.values())) != 1:
            raise ValueError(f"episode arrays differ in length: {lengths}")
        if write and self.directory is not None:
            self._write(episode, self.next_index, n, seed)
        self._append(episode, self.next_index)

    def _write(self, episode: dict[str, np.ndarray], index: int, n: int,
               seed: int | None) -> None:
        extra = {} if seed is None else {SEED_KEY: np.int64(seed)}
        buffer = io.BytesIO()
        np.savez(buffer, **episode, **extra)
        write_atomic(self.directory / f"{index:06d}-{n}.npz", buffer.getbuffer())

    def _append(self, episode: dict[str, np.ndarray], index: int) -> None:
        n = len(episode["image"])
        if not self._store:
            self._store = {k: np.empty((max(1024, n),) + v.shape[1:], v.dtype)
                           for k, v in episode.items()}
        missing = set(self._store) ^ set(episode)
        if missing:
            raise ValueError(f"episode keys {sorted(episode)} differ from stored keys "
                             f"{sorted(self._store)}")
        self._reserve(self._size + n)
        for key, value in episode.items():
            self._store[key][self._size:self._size + n] = value
        self._starts.append(self._size)
        self._lengths.append(n)
        self._indices.append(index)
        self.next_index = index + 1
        self._size += n

    def _reserve(self, size: int) -> None:
        capacity = len(next(iter(self._store.values())))
        if size <= capacity:
            return
        while capacity < size:
            capacity *= 2
        for key, array in self._store.items():
            grown = np.empty((capacity,) + array.shape[1:], array.dtype)
            grown[:self._size] = array[:self._size]
            self._store[key] = grown

    def _load_directory(self) -> None:
        for path in sorted(self.directory.glob("*.npz")):
            match = _FILE.match(path.name)
            if match is None:
                continue
            index = int(match.group(1))
            try:
                with np.load(path) as data:
                    episode = {key: data[key] for key in data.files if key != SEED_KEY}
            except Exception as error:  # noqa: BLE001 - any unreadable file is set aside
                _set_aside(path, error)
                self.next_index = index + 1
                continue
            self._append(episode, index)

    # ---------------------------------------------------------------------------- reading
    @property
    def episodes(self) -> int:
        """Number of finished episodes stored."""
        return len(self._lengths)

    @property
    def steps(self) -> int:
        """Number of steps in finished episodes."""
        return self._size

    def truncate(self, episodes: int) -> None:
        """Drop every episode of index ``episodes`` or later (memory and disk), for resuming
        from a checkpoint taken when :attr:`next_index` was ``episodes``."""
        if self.directory is not None:
            for path in self.directory.glob("*.npz"):
                match = _FILE.match(path.name)
                if match and int(match.group(1)) >= episodes:
                    path.unlink()
        keep = bisect_left(self._indices, episodes)
        if keep < len(self._starts):
            self._size = self._starts[keep]
        del self._starts[keep:], self._lengths[keep:], self._indices[keep:]
        self.next_index = min(self.next_index, episodes)

    def can_sample(self) -> bool:
        """True once at least one finished episode is as long as a chunk."""
        return any(n >= self.length for n in self._lengths)

    def sample(self, batch: int, pin_memory: bool = False) -> dict[str, torch.Tensor]:
        """Draw ``batch`` chunks of ``length`` consecutive steps, uniformly over all chunks.

        Args:
            batch: ``B``.
            pin_memory: gather into pinned host memory (for a fast, asynchronous copy to a
                GPU); only where CUDA is available (:func:`pins`), else ignored. The values and
                the random draws are the same either way.

        Returns:
            dict of CPU tensors ``[B, T, ...]`` (images ``uint8``).
        """
        if not self.can_sample():
            raise RuntimeError(f"no finished episode of at least {self.length} steps yet")
        lengths = np.asarray(self._lengths)
        chunks = np.maximum(lengths - self.length + 1, 0)
        episode = self.rng.choice(len(lengths), size=batch, p=chunks / chunks.sum())
        offset = (self.rng.random(batch) * chunks[episode]).astype(np.int64)
        first = np.asarray(self._starts)[episode] + offset
        index = first[:, None] + np.arange(self.length)[None]
        pin = pin_memory and pins("cuda")
        out = {key: _gather(array, index, pin) for key, array in self._store.items()}
        out["is_first"][:, 0] = True  # every chunk starts from a fresh latent state
        out["action"][:, 0] = 0.0  # ... so its incoming action is unknown (convention: zeros)
        return out

    def episode(self, index: int) -> dict[str, np.ndarray]:
        """One stored episode as arrays ``[L, ...]`` (a view into the store)."""
        start, n = self._starts[index], self._lengths[index]
        return {key: array[start:start + n] for key, array in self._store.items()}


def _set_aside(path: Path, error: Exception) -> None:
    """Rename an unreadable episode file to ``<name>.damaged`` and say so on stderr."""
    aside = path.with_name(path.name + ".damaged")
    path.replace(aside)
    print(f"seex: warning: replay episode {path} is unreadable ({type(error).__name__}); set "
          f"aside as {aside.name}, continuing without it", file=sys.stderr)


def _gather(array: np.ndarray, index: np.ndarray, pin: bool) -> torch.Tensor:
    """``array[index]`` as a tensor; with ``pin``, written straight into pinned memory."""
    if not pin:
        return torch.from_numpy(array[index])
    shape = (*index.shape, *array.shape[1:])
    out = torch.empty(shape, dtype=torch.from_numpy(array[:0]).dtype, pin_memory=True)
    np.take(array, index, axis=0, out=out.numpy())
    return out


def pins(device: torch.device | str) -> bool:
    """Whether batches for ``device`` go through pinned memory: a CUDA device, CUDA present."""
    return torch.device(device).type == "cuda" and torch.cuda.is_available()


def to_device(batch: dict[str, torch.Tensor],
              device: torch.device | str) -> dict[str, torch.Tensor]:
    """A sampled batch on ``device``: copied with ``non_blocking=True`` (asynchronous from
    pinned memory) for CUDA; for any other device the very same dict, unchanged."""
    if not pins(device):
        return batch
    return {key: value.to(device, non_blocking=True) for key, value in batch.items()}
