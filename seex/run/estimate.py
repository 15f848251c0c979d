"""How long a run still takes, from its own first updates (the training loop's estimate).

Updates cost almost all of a run's time on a CPU, and their cost depends on the machine (a CPU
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
