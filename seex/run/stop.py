"""Stopping a run cleanly on a signal: what SLURM, submitit and a terminal send.

While :func:`seex.run.loop.train` runs, SIGTERM (SLURM's notice before preemption or at the time
limit), SIGINT (Ctrl-C) and, in a submitit job, submitit's preemption signal (SIGUSR2 unless
``SUBMITIT_PREEMPT_SIGNAL`` names another) only set a flag. The loop finishes the update and the
environment step in progress, writes a checkpoint and then:

- for submitit's preemption signal, hands it on to submitit's handler (which requeues the job
  and exits, so a sweep goes on by itself);
- otherwise raises :class:`~seex.errors.Stopped`, which ``seex`` turns into the line "stopped by
  SIGTERM at frame N; rerun the same command to resume" and the exit status 128 + the signal.
  In a SLURM job a SIGTERM means the job is being ended (``scontrol requeue``, a preemption,
  ``scancel``, the time limit): the job exits without a result, so a requeued job resumes from
  the checkpoint and submitit's waiting launcher waits for it (submitit's own SIGTERM handler
  only logs, and would leave training to go on until SLURM kills it).

A signal that comes during the last frame, the final snapshot or the final evaluation lets the
run finish (it would have nothing left to resume). A second signal while the first is being
handled stops at once (``KeyboardInterrupt``), as a second Ctrl-C does elsewhere; the last
checkpoint is then the resume point.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from seex.errors import Stopped


class StopSignals:
    """The signals received while training (at most one is acted on).

    Attributes:
        received: the signal number received, 0 while none came.
    """

    def __init__(self):
        self.received = 0
        self.previous: dict[int, Any] = {}

    def handle(self, signum: int, frame: Any = None) -> None:
        """The signal handler: remember the first signal, stop at once on a second one."""
        if self.received:
            raise KeyboardInterrupt
        self.received = signum

    def stop(self, frame: int) -> None:
        """After the checkpoint: hand submitit's preemption signal on, or raise :class:`Stopped`.

        Raises:
            Stopped: on SIGTERM or SIGINT, and on a preemption signal nobody else handles.
        """
        signum, self.received = self.received, 0
        previous = self.previous.get(signum)
        if signum not in (signal.SIGTERM, signal.SIGINT) and callable(previous):
            previous(signum, None)  # submitit's preemption signal: requeue and exit
            return
        name = signal.Signals(signum).name
        raise Stopped(f"stopped by {name} at frame {frame}; rerun the same command to resume",
                      status=128 + signum)


def watched() -> list[int]:
    """SIGTERM, SIGINT and submitit's preemption signal where submitit handles it."""
    numbers = [signal.SIGTERM, signal.SIGINT]
    name = "SIG" + os.environ.get("SUBMITIT_PREEMPT_SIGNAL", "USR2").upper().removeprefix("SIG")
    preempt = getattr(signal, name, None)
    if preempt is not None and preempt not in numbers and callable(signal.getsignal(preempt)):
        numbers.append(preempt)
    return numbers


@contextmanager
def stop_signals() -> Iterator[StopSignals]:
    """Catch :func:`watched` signals for the duration (only in the main thread, the only one
    Python delivers signals to; elsewhere nothing is caught)."""
    signals = StopSignals()
    if threading.current_thread() is not threading.main_thread():
        yield signals
        return
    for number in watched():
        signals.previous[number] = signal.signal(number, signals.handle)
    try:
        yield signals
    finally:
        for number, previous in signals.previous.items():
            signal.signal(number, previous)
