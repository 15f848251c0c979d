"""What a run costs: the memory its replay takes, known from its config before the first frame,
and the time it still takes, from its own first updates (the training loop's estimate).

Memory. A run stores every step of its finished episodes in memory (images ``uint8``), so its
replay's size follows from the config alone: the frames, the domain's action repeat, action
size and episode length (:data:`seex.envs.registry.STEPPING`), the image size and every key
stored (:func:`seex.replay.step_layout`). :func:`replay_memory` computes it, the replay is
allocated once for that many steps, and :func:`check_memory` refuses a run whose replay does
not fit in the memory available (:func:`seex.memory.available_memory`) before anything is
written. ``replay.capacity=N`` keeps only the newest ``N`` steps in memory.

Time. Updates cost almost all of a run's time on a CPU, and their cost depends on the machine (a CPU
without native bf16, the threads, the preset), so the loop measures it: after
:data:`MEASURED_UPDATES` updates (the first one, which warms up, left out) it knows the seconds
per update and per frame of everything else since updates began, prints one line with the time
left, hands the :class:`Expected` to the listeners (``seex demo`` adds the phases that follow),
and keeps it up to date for the progress bar. In a job of a submitit launcher the estimate is
also held against the job's time limit (:func:`time_limit_warning`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from seex.envs.registry import STEPPING, Stepping, domain_of
from seex.errors import SeexError
from seex.files import byte_size
from seex.memory import available_memory

#: The share of the memory available that the replay.capacity a refusal suggests would fill.
SUGGESTED_SHARE = 0.5

#: Updates timed before the estimate is first told (after the warm-up update).
MEASURED_UPDATES = 5

_LISTENERS: list[Callable[[Expected], None]] = []


@dataclass(frozen=True)
class Expected:
    """A run's measured speed and what is left of it.

    Attributes:
        phase: ``pretrain`` or ``finetune``.
        update_seconds: seconds per update, measured.
        frame_seconds: seconds per frame of everything but the updates (acting, the
            environment, logging), measured since updates began.
        updates_left: updates still to come.
        frames_left: frames still to come.
    """

    phase: str
    update_seconds: float
    frame_seconds: float
    updates_left: int
    frames_left: int

    @property
    def seconds_left(self) -> float:
        return self.updates_left * self.update_seconds + self.frames_left * self.frame_seconds


@contextmanager
def listen(listener: Callable[[Expected], None]) -> Iterator[None]:
    """Call ``listener`` with each run's first :class:`Expected` while inside."""
    _LISTENERS.append(listener)
    try:
        yield
    finally:
        _LISTENERS.remove(listener)


def minutes(seconds: float) -> str:
    """``seconds`` for a person: ``"35 min"``, ``"40 s"``."""
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


class Estimator:
    """Measures a phase's updates as the loop runs them (:meth:`observe` after each step)."""

    def __init__(self, phase: str, frames: int, train_every: int):
        self.phase, self.frames, self.every = phase, int(frames), max(int(train_every), 1)
        self._start: tuple[float, int, int, float] | None = None
        self.expected: Expected | None = None

    def observe(self, frame: int, updates: int, update_seconds: float) -> None:
        """Called after each loop step with the counters and the updates' seconds so far."""
        if updates == 0:
            return
        now = time.perf_counter()
        if self._start is None:  # the warm-up update is not timed
            self._start = (now, frame, updates, update_seconds)
            return
        start, frame0, updates0, spent0 = self._start
        done = updates - updates0
        if done < MEASURED_UPDATES:
            return
        spent = update_seconds - spent0
        other = max(now - start - spent, 0.0) / max(frame - frame0, 1)
        left = max(self.frames - frame, 0)
        first = self.expected is None
        self.expected = Expected(self.phase, spent / done, other, left // self.every, left)
        if first:
            tell(self.expected)

    def postfix(self) -> str | None:
        """The progress bar's ``eta`` (``None`` before the first estimate)."""
        return None if self.expected is None else minutes(self.expected.seconds_left)


def tell(expected: Expected) -> None:
    """Print the first estimate of a run and hand it to the listeners."""
    print(f"seex {expected.phase}: {expected.update_seconds:.2f} s per update on this machine "
          f"(measured); about {minutes(expected.seconds_left)} to go "
          f"({expected.updates_left} updates, {expected.frames_left} frames)",
          file=sys.stderr, flush=True)
    for listener in list(_LISTENERS):
        listener(expected)


# ------------------------------------------------------------------------------- memory
@dataclass(frozen=True)
class ReplayMemory:
    """A run's replay in memory, from its config.

    Attributes:
        run_steps: the steps of every episode the run finishes (each episode stores its
            agent steps and its first observation).
        steps: the steps kept in memory: ``run_steps``, or ``replay.capacity`` where lower.
        step_bytes: the bytes of one step, every key stored (:func:`seex.replay.step_bytes`).
        keys: the keys stored.
        capacity: ``replay.capacity`` (0: none given).
        available: the bytes of memory available now (``None``: unknown here).
        source: where ``available`` comes from.
    """

    run_steps: int
    steps: int
    step_bytes: int
    keys: tuple[str, ...]
    capacity: int
    available: int | None
    source: str

    @property
    def bytes(self) -> int:
        """The bytes the replay allocates."""
        return self.steps * self.step_bytes

    def line(self, kind: str) -> str:
        """The run's first line about it."""
        kept = (f"; replay.capacity={self.capacity} of the run's {self.run_steps} steps, the "
                "oldest episodes leave memory first" if self.steps < self.run_steps else "")
        have = ("available memory unknown here, not checked" if self.available is None else
                f"{byte_size(self.available)} available ({self.source})")
        return (f"seex {kind}: replay {byte_size(self.bytes)} in memory, allocated once "
                f"({self.steps} steps x {self.step_bytes} bytes: {', '.join(self.keys)}){kept}; "
                f"{have}")

    def as_dict(self) -> dict[str, Any]:
        """For the metrics header."""
        return {"steps": self.steps, "run_steps": self.run_steps, "bytes": self.bytes,
                "available": self.available, "available_source": self.source}


def run_steps(frames: int, stepping: Stepping, envs: int = 1, max_episode_frames: int = 0) -> int:
    """The steps a run of ``frames`` frames stores: each of ``envs`` workers steps once per
    loop step (``envs`` x action repeat frames), and every episode it finishes stores its
    agent steps plus its first observation (the last, unfinished episodes store nothing)."""
    repeat = stepping.action_repeat
    length = stepping.episode_steps
    if max_episode_frames > 0:  # the loop cuts an episode once it has that many frames
        length = min(length, -(-max_episode_frames // repeat))
    per_worker = -(-int(frames) // (envs * repeat))
    return envs * (per_worker // length) * (length + 1)


def replay_memory(cfg) -> ReplayMemory:
    """The replay memory of a pre-training or fine-tuning config (imports no environment).

    Raises:
        SeexError: ``replay.capacity`` is negative or holds no whole episode of the task.
    """
    from seex.intrinsic import registry
    from seex.intrinsic.skills import replay_extras
    from seex.replay import step_bytes, step_layout

    stepping = STEPPING[domain_of(cfg.task)]
    steps = run_steps(int(cfg.frames), stepping, int(cfg.envs), int(cfg.train.max_episode_frames))
    extras = replay_extras(registry.plugin_class(cfg.agent.name), cfg.agent.intrinsic.skills)
    layout = step_layout(stepping.action_dim, extras)
    capacity = int(cfg.replay.capacity)
    episode = stepping.episode_steps + 1
    if capacity < 0:
        raise SeexError(f"replay.capacity={capacity} must be >= 0 (0: every step of the run)")
    least = max(episode, int(cfg.agent.batch_length))
    if 0 < capacity < least:
        raise SeexError(f"replay.capacity={capacity} holds no whole episode of {cfg.task} "
                        f"({episode} steps); give replay.capacity={least} or more")
    available, source = available_memory()
    return ReplayMemory(run_steps=steps, steps=min(steps, capacity) if capacity else steps,
                        step_bytes=step_bytes(layout), keys=tuple(layout), capacity=capacity,
                        available=available, source=source)


def check_memory(memory: ReplayMemory) -> None:
    """Refuse a run whose replay does not fit in the memory available.

    Raises:
        SeexError: one line naming the replay's size, the memory available and the fixes.
    """
    if memory.available is None or memory.bytes <= memory.available:
        return
    fits = int(memory.available * SUGGESTED_SHARE) // memory.step_bytes
    fits -= fits % 1000 if fits > 10_000 else 0
    raise SeexError(
        f"the replay of this run needs {byte_size(memory.bytes)} in memory ({memory.steps} "
        f"steps x {memory.step_bytes} bytes) and this machine has {byte_size(memory.available)} "
        f"available ({memory.source}); give fewer frames, or keep fewer steps in memory with "
        f"replay.capacity=N (e.g. replay.capacity={fits}: {byte_size(fits * memory.step_bytes)}; "
        "the oldest episodes leave memory first, every episode stays on disk)")


def time_limit_warning(expected: Expected, limit_min: float, requeues: int,
                       elapsed: float) -> str | None:
    """The line that warns that a job's time limit cannot hold what is left of its run, even
    with its requeues; ``None`` when it can.

    Args:
        expected: the run's first estimate.
        limit_min: the job's time limit in minutes (each requeued job gets it again).
        requeues: requeues left after a time-out (submitit's ``max_num_timeout`` less those
            used).
        elapsed: seconds this job has run so far.
    """
    budget = limit_min * 60 * (requeues + 1) - elapsed
    if expected.seconds_left <= budget:
        return None
    return (f"seex {expected.phase}: warning: about {minutes(expected.seconds_left)} to go, but "
            f"a time limit of {limit_min:g} min per job with {requeues} requeues left holds "
            f"about {minutes(max(budget, 0))}: the run cannot finish; give a longer "
            "timeout_min= or a larger max_num_timeout= (seex sweep run)")
