"""Episode replay: whole episodes on disk as they complete, compactly in memory, uniform chunks.

Layout on disk: ``<directory>/<index:06d>-<length>.npz``, one file per finished episode, written
atomically (:func:`seex.files.write_atomic`) so that a killed process leaves either the whole
episode or nothing. Re-opening the directory loads every episode in index order, which is how a
resumed run gets its data back; a file that cannot be read (damaged by something else than seex,
a failing disk, a copy cut short) is set aside as ``<name>.damaged`` with a warning, and the
others are loaded. Episode indices are never reused, so a set-aside episode leaves a gap.

In memory, the steps of the episodes live in one array per key, so sampling ``B`` chunks of
length ``T`` is a single fancy-indexing gather, not a loop over the batch. With a ``capacity``
(what a run passes: the steps it will store, :func:`seex.run.estimate.replay_memory`, or
``replay.capacity``) the arrays are allocated once, at the first episode, for that many steps
and used as a ring: when a new episode would not fit, the oldest whole episodes leave memory
first (FIFO, as URLB-pixels' and DreamerV3's replays); a chunk is drawn from the episodes in
memory only, so it never holds a step of an evicted one. Their files stay on disk, and
re-opening the directory loads the newest episodes that fit, the very ones an uninterrupted run
holds. Without a capacity (a replay built by hand, an analysis reading a folder) the arrays are
sized for the episodes found on disk and grow by doubling after that. Images stay ``uint8``.
For a CUDA agent the gather writes straight into pinned (page-locked) host memory
(``sample(..., pin_memory=True)``) and :func:`to_device` copies it with ``non_blocking=True``;
on a CPU the batch is the plain gather.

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

from seex.envs.spaces import IMAGE_SHAPE
from seex.errors import SeexError
from seex.files import write_atomic

#: The keys every stored step has and their dtypes (the image is ``IMAGE_SHAPE``, the action
#: ``[A]``, the rest scalars); extra keys (e.g. a skill) are stored if present in every step.
STEP_DTYPES = {"image": np.uint8, "action": np.float32, "reward": np.float32,
               "is_first": np.bool_, "is_terminal": np.bool_}
CORE_KEYS = tuple(STEP_DTYPES)
SEED_KEY = "episode_seed"  # stored beside an episode's steps, never part of a batch
_FILE = re.compile(r"^(\d{6})-(\d+)\.npz$")


class Replay:
    """Whole-episode replay with uniform sampling of fixed-length chunks.

    Args:
        directory: where finished episodes are written (created if missing); ``None`` keeps
            episodes in memory only.
        length: chunk length ``T`` of sampled sequences.
        seed: seed of the sampling generator.
        capacity: steps kept in memory, allocated once; the oldest whole episodes leave memory
            first (their files stay). ``None``: no limit, the arrays grow by doubling.
        episodes: a resumed run's checkpoint count: the files of episode ``episodes`` and
            later are deleted before loading (:meth:`truncate` before the load). ``None``:
            every file is the replay's.

    Raises:
        SeexError: ``capacity`` is smaller than a chunk, or than an episode added.
    """

    def __init__(self, directory: str | Path | None, length: int, seed: int = 0,
                 capacity: int | None = None, episodes: int | None = None):
        self.directory = Path(directory) if directory is not None else None
        self.length = int(length)
        self.rng = np.random.default_rng(seed)
        self.capacity = None if capacity is None else int(capacity)
        if self.capacity is not None and self.capacity < self.length:
            raise SeexError(f"replay.capacity={self.capacity} steps is shorter than one "
                            f"sampled chunk (agent.batch_length={self.length}); give more steps")
        self._store: dict[str, np.ndarray] = {}
        self._size = 0  # steps of the episodes in memory
        self._end = 0  # position after the last step written (positions grow; store: modulo)
        self._starts: list[int] = []  # position of the first step of each episode in memory
        self._lengths: list[int] = []
        self._indices: list[int] = []  # file index of each episode (increasing)
        self.evicted = 0  # episodes that left memory (or were not loaded) for the capacity
        self.next_index = 0  # the index of the next episode written (and the files' watermark)
        self._current: dict[int, dict[str, list]] = {}  # episodes in flight, per worker
        if self.directory is not None:
            self.directory.mkdir(parents=True, exist_ok=True)
            if episodes is not None:
                self._delete_files(episodes)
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
        if self.capacity is not None and n > self.capacity:
            raise SeexError(f"an episode of {n} steps does not fit in replay.capacity="
                            f"{self.capacity} steps; give replay.capacity of at least {n}")
        if write and self.directory is not None:
            self._write(episode, self.next_index, n, seed)
        self._append(episode, self.next_index)

    def _write(self, episode: dict[str, np.ndarray], index: int, n: int,
               seed: int | None) -> None:
        extra = {} if seed is None else {SEED_KEY: np.int64(seed)}
        buffer = io.BytesIO()
        np.savez(buffer, **episode, **extra)
        write_atomic(self.directory / f"{index:06d}-{n}.npz", buffer.getbuffer())

    def _append(self, episode: dict[str, np.ndarray], index: int, reserve: int = 0) -> None:
        n = len(episode["image"])
        if not self._store:
            size = self.capacity if self.capacity is not None else max(1024, n, reserve)
            self._store = {k: np.empty((size,) + v.shape[1:], v.dtype) for k, v in episode.items()}
        missing = set(self._store) ^ set(episode)
        if missing:
            raise ValueError(f"episode keys {sorted(episode)} differ from stored keys "
                             f"{sorted(self._store)}")
        if self.capacity is None:
            self._reserve(self._end + n)
        while self._size + n > self._room:
            self._evict()
        place = self._place(self._end, n)
        for key, value in episode.items():
            self._store[key][place] = value
        self._starts.append(self._end)
        self._lengths.append(n)
        self._indices.append(index)
        self.next_index = index + 1
        self._end += n
        self._size += n

    @property
    def _room(self) -> int:
        """Steps the store holds."""
        return len(next(iter(self._store.values())))

    def _place(self, start: int, n: int) -> np.ndarray | slice:
        """Where ``n`` steps from position ``start`` lie in the store: a slice, or the rows of
        a stretch that wraps around the store's end."""
        first = start % self._room
        if first + n <= self._room:
            return slice(first, first + n)
        return (first + np.arange(n)) % self._room

    def _evict(self) -> None:
        """The oldest episode leaves memory (its file stays)."""
        self._size -= self._lengths[0]
        del self._starts[0], self._lengths[0], self._indices[0]
        self.evicted += 1

    def _reserve(self, size: int) -> None:
        capacity = self._room
        if size <= capacity:
            return
        while capacity < size:
            capacity *= 2
        for key, array in self._store.items():
            grown = np.empty((capacity,) + array.shape[1:], array.dtype)
            grown[:self._end] = array[:self._end]
            self._store[key] = grown

    def _files(self) -> list[tuple[int, int, Path]]:
        """``(index, steps, path)`` of the episode files, in index order."""
        found = [(int(m.group(1)), int(m.group(2)), path)
                 for path in self.directory.glob("*.npz") if (m := _FILE.match(path.name))]
        return sorted(found)

    def _delete_files(self, episodes: int) -> None:
        for index, _, path in self._files():
            if index >= episodes:
                path.unlink()

    def _load_directory(self) -> None:
        """Load the episode files: all of them, or with a capacity the newest that fit."""
        files = self._files()
        kept = 0  # the first file loaded
        if self.capacity is not None:
            kept, total = len(files), 0
            while kept and total + files[kept - 1][1] <= self.capacity:
                kept -= 1
                total += files[kept][1]
            self.evicted += kept
        reserve = sum(n for _, n, _ in files[kept:])
        for index, _, path in files[kept:]:
            try:
                with np.load(path) as data:
                    episode = {key: data[key] for key in data.files if key != SEED_KEY}
            except Exception as error:  # noqa: BLE001 - any unreadable file is set aside
                _set_aside(path, error)
                continue
            self._append(episode, index, reserve)
        if files:  # the watermark: an index is never reused, a set-aside one's neither
            self.next_index = max(self.next_index, files[-1][0] + 1)

    # ---------------------------------------------------------------------------- reading
    @property
    def episodes(self) -> int:
        """Number of finished episodes in memory."""
        return len(self._lengths)

    @property
    def steps(self) -> int:
        """Number of steps of the finished episodes in memory."""
        return self._size

    @property
    def nbytes(self) -> int:
        """Bytes the in-memory store takes (allocated; 0 before the first episode)."""
        return sum(array.nbytes for array in self._store.values())

    def truncate(self, episodes: int) -> None:
        """Drop every episode of index ``episodes`` or later (memory and disk), for resuming
        from a checkpoint taken when :attr:`next_index` was ``episodes``. With a capacity,
        episodes that had left memory come back from disk as far as they fit."""
        if self.directory is not None:
            self._delete_files(episodes)
        keep = bisect_left(self._indices, episodes)
        dropped = keep < len(self._starts)
        if dropped:
            self._end = self._starts[keep]
            self._size -= sum(self._lengths[keep:])
        del self._starts[keep:], self._lengths[keep:], self._indices[keep:]
        self.next_index = min(self.next_index, episodes)
        if dropped and self.evicted and self.directory is not None:
            self._store, self._size, self._end, self.evicted = {}, 0, 0, 0
            del self._starts[:], self._lengths[:], self._indices[:]
            self._load_directory()

    def can_sample(self) -> bool:
        """True once at least one finished episode is as long as a chunk."""
        return any(n >= self.length for n in self._lengths)

    def sample(self, batch: int, pin_memory: bool = False) -> dict[str, torch.Tensor]:
        """Draw ``batch`` chunks of ``length`` consecutive steps, uniformly over all chunks of
        the episodes in memory.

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
        index = (first[:, None] + np.arange(self.length)[None]) % self._room
        pin = pin_memory and pins("cuda")
        out = {key: _gather(array, index, pin) for key, array in self._store.items()}
        out["is_first"][:, 0] = True  # every chunk starts from a fresh latent state
        out["action"][:, 0] = 0.0  # ... so its incoming action is unknown (convention: zeros)
        return out

    def episode(self, index: int) -> dict[str, np.ndarray]:
        """The ``index``-th episode in memory as arrays ``[L, ...]`` (a view into the store,
        a copy where it wraps around the store's end)."""
        place = self._place(self._starts[index], self._lengths[index])
        return {key: array[place] for key, array in self._store.items()}


def step_layout(action_dim: int, extras: dict | None = None) -> dict[str, tuple[tuple, type]]:
    """``{key: (shape, dtype)}`` of one stored step: :data:`STEP_DTYPES` with the image's and
    the ``action_dim``-dimensional action's shapes, and ``extras`` (what an agent stores beside,
    e.g. ``{"skill": ((Z,), np.float32)}``)."""
    shapes = {"image": IMAGE_SHAPE, "action": (int(action_dim),)}
    core = {key: (shapes.get(key, ()), dtype) for key, dtype in STEP_DTYPES.items()}
    return core | dict(extras or {})


def step_bytes(layout: dict[str, tuple[tuple, type]]) -> int:
    """Bytes one step of ``layout`` (:func:`step_layout`) takes in memory."""
    return sum(int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
               for shape, dtype in layout.values())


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
