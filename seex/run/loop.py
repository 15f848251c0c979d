"""The one training loop. Pre-training and fine-tuning are two configurations of it.

A :class:`Phase` says what differs (the reward behaviour maximises, the policy during the seed
frames, whether snapshots or evaluations are due); :func:`train` reads like the protocol:

    until the frame budget is spent:
        act (random / pre-trained actor during the seed frames, the agent after), step, store
        every `train_every` frames after the seed frames: one agent update on a replay batch
        every `log_every` frames: a metrics line (means over the window); at snapshot frames:
        a snapshot
        every `eval_every` frames (fine-tuning): evaluate; every `media_every`: a strip PNG
        at an episode end after `checkpoint_every` frames: a resumable checkpoint
        on SIGTERM / SIGINT: a checkpoint at once, then stop (:mod:`seex.run.stop`)

An update whose loss or gradient is not finite is not applied (each optimiser checks its own);
the loop counts them (``*/nonfinite``: updates skipped since the previous metrics line) and stops
the run after ``train.max_nonfinite`` in a row, before anything else is written. An update that
was applied but left a weight non-finite (a learning rate far too high: finite losses and
gradients, a step that overflows), or an action that is not finite although the weights are
(activations that overflow), stops the run at once, before the action reaches an environment,
with one line naming the module, the losses of the last update and the frame
(:class:`NonFinite`); checkpoints and snapshots never hold a non-finite tensor
(:func:`seex.run.checkpoint.save`), so the last ones written stay the run's.

Frames are environment frames (agent steps × action repeat), as in URLB.

A metrics line holds each update metric's mean over the updates of its window (since the
previous line) that reported it (a line without updates has none), and, over the window's actions
after the seed frames, ``<phase>/action/mean_abs`` (mean ``|a|`` over action components) and
``<phase>/action/saturated`` (the share of components with ``|a| >`` :data:`SATURATED`). A
resumed run's first window starts at the checkpoint.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from seex.augment import augment_batch
from seex.behavior.actor_critic import SATURATED
from seex.envs import EXPERT_SCORES
from seex.errors import SeexError
from seex.jsonio import append_jsonl
from seex.nets.finite import all_finite, first_nonfinite_output, floating_tensors
from seex.replay import STEP_DTYPES, pins, to_device
from seex.run import checkpoint
from seex.run.estimate import Estimator
from seex.run.media import write_strip
from seex.run.stop import StopSignals, stop_signals

#: Episode seeds are ``run seed × SEED_STRIDE + SEED_OFFSETS[use] + index``: training episodes
#: of pre-training and of fine-tuning, the evaluation episodes (``index`` = the frame) and the
#: random-action baseline of ``seex analyze coverage`` never share a seed, hence never a
#: physics initialisation or a video offset.
SEED_STRIDE = 1_000_003
SEED_OFFSETS = {"pretrain": 0, "finetune": 250_000, "eval": 500_000, "baseline": 900_000}


def episode_seed(run_seed: int, use: str, index: int) -> int:
    """The seed of episode ``index`` of ``use`` (a phase name or ``eval``) in a run."""
    return int(run_seed) * SEED_STRIDE + SEED_OFFSETS[use] + int(index)


class Every:
    """True once each time the counter crosses a multiple of ``period`` (0 = never)."""

    def __init__(self, period: int, start: int = 0):
        self.period, self.last = int(period), int(start)

    def __call__(self, frame: int) -> bool:
        return self.count(frame) > 0

    def count(self, frame: int) -> int:
        """How many multiples of ``period`` were crossed since the last call."""
        if self.period <= 0:
            return 0
        crossed = frame // self.period - self.last // self.period
        self.last = frame
        return max(crossed, 0)


class Window:
    """Weighted means of named values over a logging window; :meth:`means` empties it."""

    def __init__(self):
        self.sums: dict[str, float] = {}
        self.weights: dict[str, float] = {}

    def add(self, values: dict[str, float], weight: float = 1.0) -> None:
        """Fold ``values`` in, each counting ``weight`` times."""
        for key, value in values.items():
            self.sums[key] = self.sums.get(key, 0.0) + weight * value
            self.weights[key] = self.weights.get(key, 0.0) + weight

    def means(self) -> dict[str, float]:
        """The mean of each value since the last call."""
        means = {key: total / self.weights[key] for key, total in self.sums.items()}
        self.sums, self.weights = {}, {}
        return means


def action_metrics(actions: np.ndarray, phase: str) -> dict[str, float]:
    """Mean ``|a|`` and the share of saturated components of actions ``[N, A]``."""
    magnitude = np.abs(actions)
    return {f"{phase}/action/mean_abs": float(magnitude.mean()),
            f"{phase}/action/saturated": float((magnitude > SATURATED).mean())}


class Until:
    """True while the counter is below ``limit``."""

    def __init__(self, limit: int):
        self.limit = int(limit)

    def __call__(self, frame: int) -> bool:
        return frame < self.limit


@dataclass
class Phase:
    """What distinguishes pre-training from fine-tuning.

    Attributes:
        name: metric namespace, ``pretrain`` or ``finetune``.
        frames: frame budget of the phase.
        reward: what behaviour maximises: ``intrinsic``, ``extrinsic`` or ``none`` (random
            actions throughout, no behaviour learning).
        seed_policy: the policy of the seed frames: ``random`` or ``agent``.
        snapshots: frames at which snapshots are written (the end always gets one).
        evaluate: whether evaluations run every ``eval_every`` frames.
    """

    name: str
    frames: int
    reward: str
    seed_policy: str
    snapshots: list[int] = field(default_factory=list)
    evaluate: bool = False


@dataclass
class Counters:
    """Progress of a run; saved in checkpoints. ``episode`` counts episodes *started* (it picks
    the next episode's seed); finished episodes are in the replay."""

    frame: int = 0
    episode: int = 0
    updates: int = 0

    def as_dict(self) -> dict[str, int]:
        return {"frame": self.frame, "episode": self.episode, "updates": self.updates}


@dataclass
class Run:
    """Everything the loop works on. Built by :mod:`seex.run.commands` (tests inject fakes).

    ``env`` is an :class:`~seex.run.workers.EnvPool` (one or several environment workers);
    ``snapshot_data()`` returns the extra fields of snapshots (config, kind); ``progress`` is a
    callable ``(counters, info) -> None``.
    """

    cfg: Any
    run_dir: Path
    agent: Any
    replay: Any
    logger: Any
    env: Any
    eval_env: Any
    action_repeat: int
    rng: np.random.Generator
    snapshot_data: Callable[[], dict]
    progress: Callable[[Counters, dict], None] = lambda counters, info: None
    counters: Counters = field(default_factory=Counters)
    shift_generator: torch.Generator = field(default_factory=torch.Generator)

    def episode_seed(self, index: int, phase: str = "pretrain") -> int:
        """Seed of training episode ``index`` of ``phase``: deterministic, so a resumed run sees
        the same (:func:`episode_seed`)."""
        return episode_seed(self.cfg.seed, phase, index)


def train(run: Run, phase: Phase) -> None:
    """Run ``phase`` from ``run.counters`` to ``phase.frames`` frames.

    With several environment workers, the actions go out, the due updates run while the
    workers step, and then the results come back (collection overlaps training).

    Raises:
        Stopped: a stop signal came (a checkpoint of the frame it came at is written first;
            one that comes during the last frame, the final snapshot or evaluation lets the
            run finish instead).
        SeexError: ``train.max_nonfinite`` updates in a row were not finite, or the model
            diverged (:class:`NonFinite`).
    """
    with stop_signals() as signals:
        _loop(run, phase, signals)
        save_snapshot(run, run.counters.frame)
        if phase.evaluate and (not run.cfg.train.eval_every or
                               run.counters.frame % run.cfg.train.eval_every):
            evaluation(run, phase)  # the final score is always measured at the last frame


def _loop(run: Run, phase: Phase, signals: StopSignals) -> None:
    cfg, c = run.cfg.train, run.counters
    start = c.frame
    update, log, media = Every(cfg.train_every, start), Every(cfg.log_every, start), Every(
        cfg.media_every, start)
    evaluate = Every(cfg.eval_every if phase.evaluate else 0, start)
    checkpoint_due = Every(cfg.checkpoint_every, start)
    pending_checkpoint, until, window = False, Until(phase.frames), Window()
    nonfinite = NonFinite(cfg.get("max_nonfinite", 10))
    episodes = [_Episode(run, worker, phase.name) for worker in range(run.env.size)]
    state, clock, step = None, _Clock(c.frame, c.updates), run.env.size * run.action_repeat
    estimator, updates0 = Estimator(phase.name, phase.frames, cfg.train_every), c.updates
    while until(c.frame):
        seeding = c.frame < cfg.seed_frames
        with clock.timing("act"):
            actions, state, extras = _act(run, phase, episodes, state, seeding, nonfinite)
        run.env.step_async(actions)
        if not seeding:
            window.add(action_metrics(actions, phase.name), weight=actions.size)
        c.frame += step
        for _ in range(update.count(c.frame)):
            if not seeding and run.replay.can_sample():
                with clock.timing("update"):
                    metrics = _update(run, phase)
                window.add(metrics)
                nonfinite.check(run, metrics, c.frame, _probe(run, episodes))
        with clock.timing("env"):
            results = run.env.step_wait()
        ended = [e for i, (e, result) in enumerate(zip(episodes, results, strict=True))
                 if e.record(actions[i], result, cfg.max_episode_frames,
                             {key: value[i] for key, value in extras.items()})]
        if log(c.frame):
            run.logger.write(c.frame, {**window.means(), **nonfinite.take(),
                                       **clock.perf(c.frame, c.updates)})
        if phase.evaluate and evaluate(c.frame):
            evaluation(run, phase)
        if media(c.frame) and run.replay.can_sample():
            _media(run, phase)
        _maybe_snapshot(run, phase, c.frame, step)
        pending_checkpoint |= checkpoint_due(c.frame)
        estimator.observe(c.frame, c.updates - updates0, clock.update_seconds)
        eta = estimator.postfix()
        for episode in ended:
            run.replay.end_episode(episode.worker, seed=episode.seed)
            run.logger.write(c.frame, {"episode/return": episode.ret,
                                       "episode/length": episode.length})
            run.progress(c, {"return": episode.ret, "eta": eta})
        stopping = signals.received and until(c.frame)
        if until(c.frame) and (stopping or (ended and pending_checkpoint)):
            save_checkpoint(run)  # episodes still in flight are collected again on resume
            pending_checkpoint = False
        if stopping:
            signals.stop(c.frame)  # raises Stopped, or hands the signal on (submitit)
        for episode in ended:
            if until(c.frame):
                episode.start()
        if not ended:
            run.progress(c, {"eta": eta})


class NonFinite:
    """Non-finite values in training, caught before they are written or acted on.

    Updates whose loss or gradient was not finite (skipped by their optimiser, the
    ``*/nonfinite`` metrics: 1 when skipped) are counted since the last metrics line and in a
    row; ``limit`` in a row stop the run. Weights that are not finite after an update (one
    fused check over every parameter and buffer) and actions that are not finite
    (:meth:`check_actions`) stop it at once. Each with one line naming what diverged
    (:func:`diagnosis`), the losses of the last update and the frame.

    Args:
        limit: how many skipped updates in a row stop the run (0: never).
    """

    def __init__(self, limit: int):
        self.limit = int(limit)
        self.since_log: dict[str, float] = {}
        self.in_a_row: dict[str, int] = {}
        self.losses: dict[str, float] = {}  # of the last update
        self._weights: list[torch.Tensor] | None = None  # the agent's, listed once

    def check(self, run: Run, metrics: dict[str, float], frame: int,
              probe: Callable[[], Any]) -> None:
        """After an update: count its skipped steps, keep its losses, and stop if an optimiser
        skipped ``limit`` steps in a row or a weight of the agent is not finite (one fused
        check). ``probe`` runs the policy on the current observations, to find the first
        module whose output is not finite.

        Raises:
            SeexError: naming the modules, the update's losses and the frame.
        """
        self.losses = {key: value for key, value in metrics.items() if key.endswith("/loss")}
        for key, skipped in metrics.items():
            if not key.endswith("/nonfinite"):
                continue
            self.since_log[key] = self.since_log.get(key, 0.0) + skipped
            self.in_a_row[key] = self.in_a_row.get(key, 0) + 1 if skipped else 0
            if self.limit and self.in_a_row[key] >= self.limit:
                loss = key.removesuffix("/nonfinite") + "/loss"
                raise self.diverged(run, frame, probe, (
                    f"{loss} or its gradient was not finite in {self.limit} updates in a row "
                    "(each skipped; train.max_nonfinite sets the limit)"))
        agent = run.agent
        if not isinstance(agent, nn.Module):
            return
        if self._weights is None:
            self._weights = floating_tensors(agent)
        if not all_finite(self._weights):
            raise self.diverged(run, frame, probe)

    def check_actions(self, run: Run, actions: np.ndarray, frame: int,
                      again: Callable[[], Any]) -> None:
        """Before the environments step: stop if an action of the agent is not finite
        (``again`` repeats the call that chose it, to find the module that failed).

        Raises:
            SeexError: naming the first module whose output was not finite.
        """
        if not np.isfinite(actions).all():
            raise self.diverged(run, frame, again, "the agent's action is not finite")

    def diverged(self, run: Run, frame: int, again: Callable[[], Any],
                 seen: str = "") -> SeexError:
        """The one line of a run that diverged at ``frame`` (``seen``: what was caught)."""
        what, hint = diagnosis(run.agent, again)
        losses = ", ".join(f"{key}={value:.3g}" for key, value in self.losses.items())
        kept = checkpoint.checkpoints(run.run_dir / "checkpoints")
        kept = f"its last checkpoint ({kept[0].name})" if kept else "no checkpoint yet"
        return SeexError(
            f"the model diverged at frame {frame}: {'; '.join(filter(None, (seen, what)))} "
            f"(the losses of the last update: {losses or 'none yet'}); the run stopped before "
            f"acting on it, with {kept} and its snapshots as they were; {hint} and start a new "
            "run_dir")

    def take(self) -> dict[str, float]:
        """The counts since the last call (for a metrics line), then zero."""
        counts, self.since_log = self.since_log, dict.fromkeys(self.since_log, 0.0)
        return counts


def diagnosis(agent: Any, again: Callable[[], Any]) -> tuple[str, str]:
    """What went non-finite in ``agent`` and which learning rate to lower.

    Names the modules whose weights are not finite, the first module whose output is not
    finite when ``again`` runs (a forward pass, watched), and the largest finite weight (the
    usual cause: a learning rate far too high makes finite but huge weights, whose activations
    overflow); the hint names the learning rate of the optimiser that moved the non-finite
    weights, else that of the largest one.
    """
    hint = "lower the learning rates (agent.optim.*_lr) or look for corrupted inputs"
    if not isinstance(agent, nn.Module):
        return "", hint
    named = dict(agent.named_parameters()) | dict(agent.named_buffers())
    named = {key: t for key, t in named.items() if t.is_floating_point() and t.numel()}
    bad = checkpoint.nonfinite(named)
    modules = list(dict.fromkeys(_module(key) for key in bad))
    parts = []
    if modules:
        more = f" and {len(modules) - 3} more modules" if len(modules) > 3 else ""
        verb = "holds" if len(modules) == 1 else "hold"
        parts.append(f"{', '.join(modules[:3])}{more} {verb} non-finite values")
    found = first_nonfinite_output(agent, again)
    if found is not None:
        source = "from finite inputs" if found[1] else "from non-finite inputs"
        parts.append(f"{found[0]} gives the first non-finite output of the policy ({source})")
    size = {key: float(t.detach().abs().max()) for key, t in named.items() if key not in bad}
    rates = [rate for key in bad if (rate := _learning_rate(agent, named[key]))]
    if size and parts:  # something is not finite: the weights that grew most are the lead
        largest = max(size, key=size.get)
        parts.append(f"the largest weight is {size[largest]:.2g} in {_module(largest)}")
        rates += [rate for rate in [_learning_rate(agent, named[largest])] if rate]
    if rates:
        hint = f"lower {rates[0]}"
    return "; ".join(parts), hint


def _module(name: str) -> str:
    """The module that holds a parameter or buffer: ``a.b.weight`` → ``a.b``."""
    return name.rpartition(".")[0] or name


def _learning_rate(agent: Any, weight: torch.Tensor) -> str:
    """``agent.optim.<name>_lr (now <value>)`` of the optimiser of ``weight`` (``""``:
    none)."""
    optimizers = getattr(agent, "optimizers", None)
    for name, optimizer in (optimizers() if callable(optimizers) else {}).items():
        if any(p is weight for p in getattr(optimizer, "parameters", [])):
            return f"agent.optim.{name}_lr (now {optimizer.adam.param_groups[0]['lr']:g})"
    return ""


class _Episode:
    """The episode in flight in one environment worker; writes each step to replay."""

    def __init__(self, run: Run, worker: int, phase: str):
        self.run, self.worker, self.phase = run, worker, phase
        self.start()

    def start(self) -> None:
        """Reset the worker's environment with the next episode seed."""
        run = self.run
        self.ret, self.length = 0.0, 0
        self.seed = run.episode_seed(run.counters.episode, self.phase)
        self.obs = run.env.reset(self.worker, self.seed)
        run.counters.episode += 1

    def record(self, action: np.ndarray, result: tuple, max_frames: int,
               extras: dict[str, np.ndarray]) -> bool:
        """Store one step; True when the episode is over (or cut at ``max_frames``).

        ``extras`` are per-step values the agent asks to keep in replay (e.g. a skill); the
        episode's first step, stored here with zeros of the same shapes, had none yet.
        """
        replay, obs = self.run.replay, self.obs
        if self.length == 0:
            zeros = np.zeros_like(action, np.float32)
            first = _replay_step(obs["image"], zeros, 0.0, True, False)
            replay.add_step(first | {k: np.zeros_like(v) for k, v in extras.items()}, self.worker)
        obs, reward, terminated, truncated = result
        self.obs, self.ret, self.length = obs, self.ret + reward, self.length + 1
        step = _replay_step(obs["image"], action, reward, False, terminated)
        replay.add_step(step | extras, self.worker)
        cut = max_frames > 0 and self.length * self.run.action_repeat >= max_frames
        return terminated or truncated or cut


def _replay_step(image, action, reward, first, terminal) -> dict[str, np.ndarray]:
    values = {"image": image, "action": action, "reward": reward, "is_first": first,
              "is_terminal": terminal}
    return {key: np.asarray(values[key], dtype) for key, dtype in STEP_DTYPES.items()}


def _act(run: Run, phase: Phase, episodes: list[_Episode], state, seeding: bool,
         nonfinite: NonFinite):
    """Actions ``[N, A]`` for every worker, the agent's recurrent state, and the values the
    agent wants stored in replay with the step (``state["replay"]``: name → ``[N, ...]``).

    Raises:
        SeexError: an action of the agent is not finite (:meth:`NonFinite.check_actions`).
    """
    space = run.env.action_space
    if phase.reward == "none" or (seeding and phase.seed_policy == "random"):
        shape = (len(episodes), *space.shape)
        actions = run.rng.uniform(space.low, space.high, shape).astype(np.float32)
        return actions, state, _random_extras(run.agent, len(episodes))
    obs = _observations(episodes)
    action, after = run.agent.act(obs, state, mode="train")
    action = np.asarray(action, np.float32)
    nonfinite.check_actions(run, action, run.counters.frame,
                            lambda: run.agent.act(obs, state, mode="train"))
    extras = after.get("replay", {}) if isinstance(after, dict) else {}
    return action, after, {k: np.asarray(v) for k, v in extras.items()}


def _observations(episodes: list[_Episode]) -> dict[str, np.ndarray]:
    """The agent's input: every worker's current image and whether its episode just began."""
    return {"image": np.stack([e.obs["image"] for e in episodes]),
            "is_first": np.asarray([e.length == 0 for e in episodes])}


def _probe(run: Run, episodes: list[_Episode]) -> Callable[[], Any]:
    """A forward pass of the policy on the current observations from a fresh state."""

    def act():
        obs = _observations(episodes)
        return run.agent.act({**obs, "is_first": np.ones_like(obs["is_first"])}, None,
                             mode="train")

    return act


def _random_extras(agent: Any, size: int) -> dict[str, np.ndarray]:
    """Replay extras while acting randomly: what ``agent.random_extras(size)`` gives, if any."""
    provide = getattr(agent, "random_extras", None)
    return provide(size) if provide is not None else {}


def _update(run: Run, phase: Phase) -> dict[str, float]:
    device = getattr(run.agent, "device", "cpu")

    def sample() -> dict[str, torch.Tensor]:
        batch = run.replay.sample(run.cfg.agent.batch_size, pin_memory=pins(device))
        return to_device(batch, device)  # CUDA: an asynchronous copy; CPU: the batch as it is

    prewarmed = {}
    if run.counters.updates == 0 and hasattr(run.agent, "prewarm"):  # on the seed frames
        prewarmed = run.agent.prewarm(sample)
    batch = sample()
    augment = run.cfg.get("augment")
    if augment is not None and augment.get(phase.name, False):
        batch = augment_batch(batch, augment.pad, augment.copies, run.shift_generator)
    if phase.reward == "none":  # random exploration: only the world model learns
        metrics = run.agent.update(batch, reward="intrinsic", world_model_only=True)
    else:
        metrics = run.agent.update(batch, reward=phase.reward)
    run.counters.updates += 1
    return {f"{phase.name}/{key}": value for key, value in {**prewarmed, **metrics}.items()}


def _media(run: Run, phase: Phase) -> None:
    strip = run.agent.reconstruct(run.replay.sample(1))
    write_strip(run.run_dir / "media" / f"{phase.name}_{run.counters.frame:08d}.png", strip)


class _Clock:
    """Frames and updates per second since the last log line, and where the time went."""

    PARTS = ("act", "env", "update")

    def __init__(self, frame: int, updates: int):
        self.time, self.frame, self.updates = time.perf_counter(), frame, updates
        self.spent = dict.fromkeys(self.PARTS, 0.0)
        self.update_seconds = 0.0  # all updates' seconds since the loop began (not reset)

    @contextmanager
    def timing(self, part: str):
        start = time.perf_counter()
        yield
        spent = time.perf_counter() - start
        self.spent[part] += spent
        if part == "update":
            self.update_seconds += spent

    def perf(self, frame: int, updates: int) -> dict[str, float]:
        now = time.perf_counter()
        elapsed = max(now - self.time, 1e-9)
        out = {"perf/fps": (frame - self.frame) / elapsed,
               "perf/updates_per_second": (updates - self.updates) / elapsed,
               **{f"perf/{part}_share": spent / elapsed for part, spent in self.spent.items()}}
        self.time, self.frame, self.updates = now, frame, updates
        self.spent = dict.fromkeys(self.PARTS, 0.0)
        return out


# --------------------------------------------------------------------------- evaluation
def run_episodes(agent: Any, env: Any, episodes: int, seed: int) -> list[float]:
    """Returns of ``episodes`` episodes with the actor's mean action (``mode="eval"``)."""
    returns = []
    for index in range(episodes):
        obs, _ = env.reset(seed=seed + index)
        state, total, done, first = None, 0.0, False, True
        while not done:
            batch = {"image": obs["image"][None], "is_first": np.asarray([first])}
            with torch.no_grad():
                action, after = agent.act(batch, state, mode="eval")
            action = np.asarray(action[0], np.float32)
            if not np.isfinite(action).all():
                what, hint = diagnosis(agent, functools.partial(agent.act, batch, state,
                                                                mode="eval"))
                raise SeexError(f"the agent's action is not finite in evaluation episode "
                                f"{index}: {what}; {hint}")
            state = after
            obs, reward, terminated, truncated, _ = env.step(action)
            total, done, first = total + float(reward), terminated or truncated, False
        returns.append(total)
    return returns


def score(returns: list[float], task: str, top_k: int = 0) -> dict[str, float]:
    """Mean, std and normalised score (return / expert, docs/architecture.md#protocol) of
    episode returns."""
    values = np.asarray(returns, np.float64)
    out = {"return_mean": float(values.mean()), "return_std": float(values.std()),
           "normalized_score": float(values.mean() / EXPERT_SCORES[task])}
    if top_k > 0:
        best = np.sort(values)[::-1][:top_k]
        out[f"return_top{top_k}_mean"] = float(best.mean())
        out[f"normalized_top{top_k}"] = float(best.mean() / EXPERT_SCORES[task])
    return out


def evaluation(run: Run, phase: Phase) -> dict[str, float]:
    """Evaluate now; append a line to ``eval.jsonl`` and log it."""
    cfg = run.cfg
    returns = run_episodes(run.agent, run.eval_env, cfg.train.eval_episodes,
                           seed=episode_seed(cfg.seed, "eval", run.counters.frame))
    result = {"frame": run.counters.frame, **score(returns, cfg.task, cfg.train.eval_top_k)}
    append_jsonl(run.run_dir / "eval.jsonl", result)
    run.logger.write(run.counters.frame, {f"{phase.name}/eval/{k}": v for k, v in result.items()
                                          if k != "frame"})
    return result


# ------------------------------------------------------------------ snapshots, checkpoints
def _maybe_snapshot(run: Run, phase: Phase, frame: int, step: int) -> None:
    for point in phase.snapshots:
        if frame - step < point <= frame:
            save_snapshot(run, point)


def save_snapshot(run: Run, frame: int) -> Path:
    """Write ``snapshots/snapshot_<frame>.pt`` unless it exists (snapshots are never rewritten)."""
    path = run.run_dir / "snapshots" / f"snapshot_{frame}.pt"
    if not path.exists():
        weights = {k: v for k, v in run.agent.state_dict().items() if not k.startswith("optim.")}
        checkpoint.save({"agent": weights, "frame": frame, **run.snapshot_data()}, path)
    return path


def save_checkpoint(run: Run) -> Path:
    """Write a resumable checkpoint of the whole run (at an episode boundary)."""
    data = {
        "agent": run.agent.state_dict(),
        "counters": run.counters.as_dict(),
        "rng": {"numpy": run.rng.bit_generator.state, "torch": torch.get_rng_state(),
                "replay": run.replay.rng.bit_generator.state,
                "shift": run.shift_generator.get_state()},
        "logger": {"position": run.logger.position},
        "replay": {"episodes": run.replay.next_index},  # episodes written (files 0..n-1)
        **run.snapshot_data(),
    }
    return checkpoint.save_checkpoint(data, run.run_dir / "checkpoints", run.counters.frame)


def restore(run: Run, data: dict) -> None:
    """Load a checkpoint into ``run`` (agent, counters, RNGs, replay); the logger is built after."""
    run.agent.load_state_dict(data["agent"])
    run.counters = Counters(**data["counters"])
    run.rng.bit_generator.state = data["rng"]["numpy"]
    run.replay.rng.bit_generator.state = data["rng"]["replay"]
    torch.set_rng_state(data["rng"]["torch"])
    run.shift_generator.set_state(data["rng"]["shift"])
    run.replay.truncate(int(data["replay"]["episodes"]))
