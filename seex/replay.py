"""Episode replay: whole episodes on disk as they complete, compactly in memory, uniform chunks.

Layout on disk: ``<directory>/<index:06d>-<length>.npz``, one file per finished episode, written
atomically (temporary file + rename) so that a killed process leaves either the whole episode
or nothing. Re-opening the directory loads every complete episode in index order, which is how
a resumed run gets its data back.

In memory, all steps of all episodes live in one contiguous array per key (grown by doubling),
so sampling ``B`` chunks of length ``T`` is a single fancy-indexing gather, not a loop over the
batch. Images stay ``uint8``. For a CUDA agent the gather writes straight into pinned (page-locked)
host memory (``sample(..., pin_memory=True)``) and :func:`to_device` copies it with
``non_blocking=True``; on a CPU the batch is the plain gather, as before.

Step convention (DreamerV2, see docs/interfaces.md): step ``t`` holds ``o_t``, the action that
led to it (``a_{t-1}``, zeros at the first step), the reward received with it and flags.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import torch

from seex.errors import SeexError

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
            self._write(episode, len(self._lengths), n, seed)
        self._append(episode)

    def _write(self, episode: dict[str, np.ndarray], index: int, n: int,
               seed: int | None) -> None:
        path = self.directory / f"{index:06d}-{n}.npz"
        tmp = path.with_suffix(".tmp.npz")
        extra = {} if seed is None else {SEED_KEY: np.int64(seed)}
        np.savez(tmp, **episode, **extra)
        os.replace(tmp, path)

    def _append(self, episode: dict[str, np.ndarray]) -> None:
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
            if int(match.group(1)) != len(self._lengths):
                raise SeexError(f"replay directory {self.directory} has a gap before {path.name};"
                                " the run directory is damaged: start a new run_dir")
            try:
                with np.load(path) as data:
                    episode = {key: data[key] for key in data.files if key != SEED_KEY}
            except Exception as error:  # a truncated file from a crash mid-write
                raise SeexError(f"replay episode {path} is unreadable ({error}); delete it and "
                                "the later episodes to resume, or start a new run_dir"
                                ) from None
            self._append(episode)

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
        """Drop every episode after the first ``episodes`` (memory and disk), for resuming."""
        if episodes >= self.episodes:
            return
        if self.directory is not None:
            for path in self.directory.glob("*.npz"):
                match = _FILE.match(path.name)
                if match and int(match.group(1)) >= episodes:
                    path.unlink()
        self._size = self._starts[episodes] if episodes < len(self._starts) else self._size
        del self._starts[episodes:], self._lengths[episodes:]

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
