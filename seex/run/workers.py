"""Environment workers: N environments stepped in parallel, overlapping the agent's updates.

With ``envs=1`` the environment lives in the training process and steps synchronously. With
``envs=N > 1`` each environment lives in its own process (started with ``spawn``, so no GL
context or torch thread pool is inherited); :meth:`EnvPool.step_async` sends the actions and
returns at once, the training loop runs its update, and :meth:`EnvPool.step_wait` collects the
results — collection and training overlap.

Workers ignore SIGINT and SIGTERM: a Ctrl-C or a scheduler's SIGTERM reaches every process of
the job, and the training process, which stops the run cleanly on them (:mod:`seex.run.stop`),
still needs its environments until it has written its checkpoint; it then closes the pool
(also at exit, should anything leave a pool open).
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import signal
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class EnvSpec:
    """A picklable recipe for one environment (what a worker process builds)."""

    task: str
    distractors: str
    seed: int
    render: str
    boundary: str = ""

    def build(self):
        from seex.envs import make_env, options_of

        return make_env(self.task, distractors=self.distractors, seed=self.seed,
                        render=self.render, **options_of({"boundary": self.boundary}))


def _worker(spec: EnvSpec, pipe) -> None:
    """Worker loop: build the env, then answer ``("reset", seed)`` / ``("step", action)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        env = spec.build()
        pipe.send(("ready", (env.action_space, int(getattr(env.unwrapped, "action_repeat", 1)))))
        while True:
            command, argument = pipe.recv()
            if command == "reset":
                pipe.send(("ok", env.reset(seed=argument)[0]))
            elif command == "step":
                obs, reward, terminated, truncated, _ = env.step(argument)
                pipe.send(("ok", (obs, float(reward), bool(terminated), bool(truncated))))
            elif command == "close":
                break
    except (EOFError, KeyboardInterrupt):
        pass
    except Exception as error:  # sent back and raised in the training process
        pipe.send(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc()}"))
    finally:
        pipe.close()


class EnvPool:
    """``size`` environments built from ``specs`` (in-process when there is one).

    Attributes:
        action_space: the (shared) action space.
        action_repeat: frames per agent step.
    """

    def __init__(self, specs: list[EnvSpec], build: Callable[[EnvSpec], Any] | None = None):
        self.size = len(specs)
        self._local = None
        self._pipes: list = []
        self._processes: list = []
        if self.size == 1:
            self._local = (build or EnvSpec.build)(specs[0])
            self.action_space = self._local.action_space
            self.action_repeat = int(getattr(self._local.unwrapped, "action_repeat", 1))
            return
        context = mp.get_context("spawn")
        for spec in specs:
            parent, child = context.Pipe()
            process = context.Process(target=_worker, args=(spec, child), daemon=True)
            process.start()
            child.close()
            self._pipes.append(parent)
            self._processes.append(process)
        atexit.register(self.close)  # runs before multiprocessing's own exit handler, which
        # would wait for workers that ignore its SIGTERM
        try:
            self.action_space, self.action_repeat = self._receive_all()[0]
        except BaseException:
            self.close()
            raise
        self._pending: np.ndarray | None = None

    def reset(self, index: int, seed: int) -> dict[str, np.ndarray]:
        """Start a new episode in environment ``index``; returns its first observation."""
        if self._local is not None:
            return self._local.reset(seed=seed)[0]
        self._pipes[index].send(("reset", seed))
        return self._receive(index)

    def step_async(self, actions: np.ndarray) -> None:
        """Send one action per environment (``[size, A]``); returns immediately."""
        if self._local is not None:
            self._pending = actions
            return
        for pipe, action in zip(self._pipes, actions, strict=True):
            pipe.send(("step", action))

    def step_wait(self) -> list[tuple[dict, float, bool, bool]]:
        """``(obs, reward, terminated, truncated)`` of every environment's last step."""
        if self._local is not None:
            obs, reward, terminated, truncated, _ = self._local.step(self._pending[0])
            return [(obs, float(reward), bool(terminated), bool(truncated))]
        return self._receive_all()

    def _receive(self, index: int):
        status, payload = self._pipes[index].recv()
        if status == "error":
            from seex.errors import SeexError

            raise SeexError(f"environment worker {index} failed: {payload.splitlines()[0]}")
        return payload

    def _receive_all(self) -> list:
        return [self._receive(index) for index in range(self.size)]

    def close(self) -> None:
        """Stop the workers."""
        for pipe in self._pipes:
            try:
                pipe.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for process in self._processes:
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
        for pipe in self._pipes:
            pipe.close()
        self._pipes, self._processes = [], []
        atexit.unregister(self.close)
