"""State-space coverage of a pre-training run: did exploration visit more than random actions?

Replay stores only images, so the proprioceptive states (``info["state"]``) are recovered by
**replaying the stored actions**: training episode ``i`` was reset with the seed
``seed * 1_000_003 + i`` (``seex.run.loop.episode_seed``) and the environments are
deterministic given that seed, so stepping a fresh environment with the episode's stored
actions reproduces it. (With ``envs=N`` workers, episodes are stored in the order they finish,
so the seed is looked for among the ``N`` nearest indices, by the first image.) Each replayed
image is compared with the stored one (``replay_check``); the run is ``verified`` when every
replayed episode's mean absolute pixel difference is below ``TOLERANCE`` grey levels (0 when
the GL backend is the one used in training; another backend can change anti-aliased edges
slightly, never the physics).

From the states (an evenly spaced subset of the episodes, ``episodes``; by default without the
episodes collected entirely during the random seed frames), with dimensions that never change
left out (e.g. toy_reach's fixed goal):

* ``histogram_entropy``: the entropy (nats) of each dimension's histogram, ``bins`` equal bins
  between the minimum and maximum over the run *and* the baseline (so both use the same bins),
  averaged over dimensions; its maximum is ``ln(bins)``. ``occupied`` is the mean fraction of
  non-empty bins. ``joint_entropy``: the same for the joint histogram when at most 3 dimensions
  vary (e.g. toy_reach's agent position), else ``None``.
* ``knn_entropy``: the Kozachenko–Leonenko estimate (nats) on states standardised by the pooled
  mean and std, ``ψ(N) - ψ(k) + ln V_d + d/N Σ ln ε_i`` with ``ε_i`` the distance to the
  ``k``-th neighbour (floored at ``EPS_FLOOR`` so repeated states, such as a body resting
  against a wall, stay finite), on at most ``max_states`` subsampled states;
  ``particle_entropy``: APT's bounded variant ``mean ln(1 + ε_i)``.
* ``grid_coverage``: the share of the cells of a fixed position grid (``grid``: :data:`GRIDS`,
  20 × 20 cells) that any state visited. The kNN entropy is an entropy of the *visit
  distribution*: an agent that reaches the far corners and then stays there scores below one
  that dithers in the middle. The grid says how much of the space was reached at all. Its
  bounds are fixed per domain (not taken from the states, as the histograms' are), so runs,
  baselines and analyses of other runs share the same cells; a state beyond them counts in the
  edge cell. ``toy``: the disc centre's ``x`` × ``y`` over the whole range it can take, ``[9,
  54] / 64`` of the image (its radius from each edge). ``walker``: the torso's height × its
  angle from upright, ``atan2(xz, xx)`` of its orientation: height ``[0, 1.5]`` m (measured
  under random actions: 0.06 lying on the floor, a median of 0.14, 1.30 at the start, standing;
  the stand task's target is 1.2), angle ``[-π, π]`` (every orientation, flips included;
  random actions reach ±2.3). No grid for
  quadruped and jaco (``grid`` is ``None`` and the sets have no ``grid_coverage``).
* ``grid_entropy``: the entropy (nats) of the grid's visit counts (every state counts once in
  its cell), at most ``grid_entropy_max`` = ln 400; unlike the kNN estimate it stays bounded
  for a body resting on a wall (all its states in one cell: 0).
* ``wall_share``: the share of states touching a wall: a position within ``Grid.wall`` of a
  bound (toy: 1 px, half a ``toy_explore`` step; the walker's bounds are no walls: ``None``).
* ``far_quarter``: the share of episodes that reach the quarter of the grid opposite the
  task's start corner (:data:`FAR_QUARTERS`; ``toy_explore`` starts top-left, so both
  positions in their upper half), else ``None``.
* ``saturated`` and ``action_mean_abs``: the share of the episodes' action components with
  ``|a| >`` :data:`~seex.behavior.actor_critic.SATURATED` and their mean ``|a|``. Saturation
  is judged against the null control's (the same run with ``agent.intrinsic.scale=0``), not a
  fixed number: with ``control=RUN_DIR`` that run's episodes are replayed and measured as a
  third set, ``control``, on the same bins, and ``against_control`` holds each measure's
  difference, run − control.
* ``baseline``: the same numbers for as many episodes of uniform random actions (seeds
  ``seed * 1_000_003 + 900_000 + i``), cut to the same lengths.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from math import lgamma, log, pi
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import digamma

from seex.envs import domain_of
from seex.envs.spaces import IMAGE_SIZE
from seex.envs.toy import POSITION_RANGE
from seex.errors import SeexError
from seex.replay import SEED_KEY
from seex.run.loop import action_metrics, episode_seed

#: Largest mean absolute pixel difference (grey levels) of a verified replayed episode.
TOLERANCE = 1.0
#: Floor of kNN distances in standardised units.
EPS_FLOOR = 1e-3
_EPISODE = re.compile(r"^(\d{6})-(\d+)\.npz$")


# ---------------------------------------------------------------------------------- grids
@dataclass(frozen=True)
class Grid:
    """A position grid over fixed bounds (module docstring).

    Attributes:
        dims: the names of the two positions.
        low, high: their bounds.
        position: ``info["state"]`` rows ``[N, S]`` → the positions ``[N, 2]``.
        cells: cells per position.
        wall: a position within this distance of a bound touches a wall (``None``: the bounds
            are no walls).
    """

    dims: tuple[str, str]
    low: tuple[float, float]
    high: tuple[float, float]
    position: Callable[[np.ndarray], np.ndarray]
    cells: int = 20
    wall: float | None = None

    def index(self, states: np.ndarray) -> np.ndarray:
        """The cell of each state ``[N, S]``: int ``[N, 2]`` (beyond the bounds: the edge cell)."""
        low, high = np.asarray(self.low), np.asarray(self.high)
        where = (self.position(np.asarray(states, np.float64)) - low) / (high - low)
        return np.clip(np.floor(where * self.cells), 0, self.cells - 1).astype(int)

    def counts(self, states: np.ndarray) -> np.ndarray:
        """How many of the states ``[N, S]`` lie in each cell: int ``[cells, cells]``."""
        index = self.index(states)
        flat = np.bincount(index[:, 0] * self.cells + index[:, 1], minlength=self.cells**2)
        return flat.reshape(self.cells, self.cells)

    def visited(self, states: np.ndarray) -> np.ndarray:
        """Which cells the states ``[N, S]`` visited: bool ``[cells, cells]``."""
        return self.counts(states) > 0

    def coverage(self, states: np.ndarray) -> float:
        """The share of cells that the states ``[N, S]`` visited."""
        return float(self.visited(states).mean())

    def entropy(self, states: np.ndarray) -> float:
        """The entropy (nats) of the visit counts of the states ``[N, S]``, ≤ ln(cells²)."""
        return entropy_of_counts(self.counts(states))

    def wall_share(self, states: np.ndarray) -> float | None:
        """The share of the states ``[N, S]`` with a position within ``wall`` of a bound."""
        if self.wall is None:
            return None
        position = self.position(np.asarray(states, np.float64))
        near = ((position - np.asarray(self.low) <= self.wall)
                | (np.asarray(self.high) - position <= self.wall))
        return float(near.any(1).mean())

    def far_quarter(self, episodes: list[np.ndarray], far: tuple[bool, bool]) -> float:
        """The share of episodes (each states ``[L, S]``) with a state in the quarter whose
        positions lie in the upper (``True``) or lower half of each bound (``far``)."""
        half = self.cells // 2
        reached = [np.all((self.index(states) >= half) == np.asarray(far), 1).any()
                   for states in episodes]
        return float(np.mean(reached))

    def describe(self) -> dict[str, Any]:
        """What the coverage JSON says about the grid."""
        return {"dims": list(self.dims), "low": list(self.low), "high": list(self.high),
                "cells": self.cells, "wall": self.wall, "entropy_max": log(self.cells**2)}


def _torso(states: np.ndarray) -> np.ndarray:
    """Walker: the torso's height and angle from upright (``orientations`` holds each body's
    ``xx, xz`` first, the torso's first of all; ``height`` follows the 14 of them)."""
    return np.stack([states[:, 14], np.arctan2(states[:, 1], states[:, 0])], 1)


_DISC = tuple(bound / IMAGE_SIZE for bound in POSITION_RANGE)  # info["state"] is px / 64
#: The grid of each domain that has one (module docstring).
GRIDS = {"toy": Grid(("x", "y"), (_DISC[0], _DISC[0]), (_DISC[1], _DISC[1]),
                     lambda states: states[:, :2], wall=1.0 / IMAGE_SIZE),
         "walker": Grid(("torso height", "torso angle"), (0.0, -np.pi), (1.5, np.pi), _torso)}


#: The quarter of the grid opposite each task's start corner (upper half of each position or
#: not): ``toy_explore`` starts at the lowest ``x, y`` (:class:`seex.envs.toy.ToyExplore`).
FAR_QUARTERS = {"toy_explore": (True, True)}


def grid_of(task: str) -> Grid | None:
    """The position grid of ``task``'s domain, or ``None``."""
    return GRIDS.get(domain_of(task))


# ------------------------------------------------------------------------------ entropies
def histogram_entropy(values: np.ndarray, low: float, high: float, bins: int) -> float:
    """Entropy (nats) of the histogram of ``values [N]`` with ``bins`` bins on ``[low, high]``."""
    counts, _ = np.histogram(values, bins=bins, range=(low, high))
    return entropy_of_counts(counts)


def entropy_of_counts(counts: np.ndarray) -> float:
    """``-Σ p ln p`` of a histogram's counts (any shape)."""
    p = np.asarray(counts, np.float64).reshape(-1)
    p = p[p > 0] / p.sum()
    return float(-(p * np.log(p)).sum())


def knn_distances(x: np.ndarray, k: int, chunk: int = 1024) -> np.ndarray:
    """Distance of each point of ``x [N, d]`` to its ``k``-th nearest other point ``[N]``."""
    n = len(x)
    if n <= k:
        raise ValueError(f"kNN entropy needs more than k={k} states, got {n}")
    x = np.asarray(x, np.float64)
    squares = (x * x).sum(1)
    out = np.empty(n)
    for start in range(0, n, chunk):
        block = slice(start, min(start + chunk, n))
        d2 = squares[block, None] + squares[None] - 2.0 * x[block] @ x.T
        rows = np.arange(block.stop - start)
        d2[rows, rows + start] = np.inf  # not its own neighbour
        out[block] = np.sqrt(np.maximum(np.partition(d2, k - 1, axis=1)[:, k - 1], 0.0))
    return out


def knn_entropy(x: np.ndarray, k: int) -> float:
    """Kozachenko–Leonenko entropy estimate (nats) of samples ``x [N, d]``."""
    n, d = x.shape
    eps = np.maximum(knn_distances(x, k), EPS_FLOOR)
    log_ball = 0.5 * d * log(pi) - lgamma(0.5 * d + 1.0)
    return float(digamma(n) - digamma(k) + log_ball + d * np.log(eps).mean())


def particle_entropy(x: np.ndarray, k: int) -> float:
    """APT's particle entropy ``mean ln(1 + ε_k)`` of samples ``x [N, d]``."""
    return float(np.log1p(knn_distances(x, k)).mean())


def coverage_numbers(states: np.ndarray, low: np.ndarray, high: np.ndarray, scale: np.ndarray,
                     centre: np.ndarray, bins: int, k: int, max_states: int,
                     rng: np.random.Generator) -> dict[str, Any]:
    """Every entropy of the module docstring for one set of states ``[N, d]`` (varying dims).

    Args:
        states: the states, restricted to the dimensions that vary.
        low, high: histogram ranges per dimension ``[d]``.
        scale, centre: standardisation per dimension ``[d]``.
        bins: histogram bins per dimension.
        k: neighbours.
        max_states: subsample size of the kNN estimates.
        rng: for the subsample.
    """
    per_dim = [np.histogram(states[:, j], bins=bins, range=(low[j], high[j]))[0]
               for j in range(states.shape[1])]
    joint = None
    if states.shape[1] <= 3:
        counts, _ = np.histogramdd(states, bins=bins, range=list(zip(low, high, strict=True)))
        joint = entropy_of_counts(counts)
    sample = states if len(states) <= max_states else states[
        rng.choice(len(states), max_states, replace=False)]
    standard = (sample - centre) / scale
    return {"states": int(len(states)),
            "histogram_entropy": float(np.mean([entropy_of_counts(c) for c in per_dim])),
            "histogram_entropy_per_dim": [entropy_of_counts(c) for c in per_dim],
            "occupied": float(np.mean([(c > 0).mean() for c in per_dim])),
            "joint_entropy": joint, "knn_entropy": knn_entropy(standard, k),
            "particle_entropy": particle_entropy(standard, k), "knn_states": int(len(sample)),
            "histograms": [c.tolist() for c in per_dim]}


def compare_coverage(sets: dict[str, np.ndarray | list[np.ndarray]], bins: int, k: int,
                     max_states: int, seed: int, grid: Grid | None = None,
                     far: tuple[bool, bool] | None = None,
                     actions: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Coverage of each named set of states on shared bins and standardisation, and on
    ``grid`` when one is given (module docstring).

    Args:
        sets: each set's states ``[N, S]``, or a list of its episodes' states ``[L, S]`` (the
            far-quarter share needs episodes).
        far: the far quarter of :meth:`Grid.far_quarter` (``None``: not measured).
        actions: each set's actions ``[M, A]`` (a set left out has no saturation numbers).
    """
    episodes = {name: found for name, found in sets.items() if isinstance(found, list)}
    sets = {name: np.concatenate(found) if isinstance(found, list) else found
            for name, found in sets.items()}
    pooled = np.concatenate(list(sets.values()))
    varying = np.flatnonzero(pooled.max(0) > pooled.min(0))
    if varying.size == 0:
        raise SeexError("no state dimension varies in these episodes; nothing to measure")
    pooled = pooled[:, varying]
    low, high = pooled.min(0), pooled.max(0)
    centre, scale = pooled.mean(0), pooled.std(0)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"dims": int(sets[next(iter(sets))].shape[1]),
                           "dims_used": varying.tolist(), "bins": bins, "k": k,
                           "histogram_entropy_max": log(bins),
                           "edges": [np.linspace(a, b, bins + 1).tolist()
                                     for a, b in zip(low, high, strict=True)],
                           "grid": grid.describe() if grid is not None else None}
    for name, states in sets.items():
        out[name] = coverage_numbers(states[:, varying], low, high, scale, centre, bins, k,
                                     max_states, rng)
        if grid is not None:
            out[name].update(grid_coverage=grid.coverage(states), grid_entropy=grid.entropy(states),
                             wall_share=grid.wall_share(states), far_quarter=None)
            if far is not None and name in episodes:
                out[name]["far_quarter"] = grid.far_quarter(episodes[name], far)
        if actions is not None and name in actions:
            found = action_metrics(np.asarray(actions[name]), "set")
            out[name].update(saturated=found["set/action/saturated"],
                             action_mean_abs=found["set/action/mean_abs"])
    return out


#: The measures ``against_control`` compares (module docstring).
CONTROL_MEASURES = ("grid_coverage", "grid_entropy", "wall_share", "far_quarter", "saturated",
                    "action_mean_abs", "knn_entropy")


def against_control(run: dict[str, Any], control: dict[str, Any]) -> dict[str, Any]:
    """Each measure of :data:`CONTROL_MEASURES` both sets have: the run's, the control's and
    their difference (run − control)."""
    return {key: {"run": run[key], "control": control[key], "difference": run[key] - control[key]}
            for key in CONTROL_MEASURES
            if run.get(key) is not None and control.get(key) is not None}


# ------------------------------------------------------------------------------- replaying
def replay_files(run_dir: Path) -> list[Path]:
    """The run's stored episodes ``replay/<index>-<length>.npz`` in index order."""
    files = sorted(p for p in (run_dir / "replay").glob("*.npz") if _EPISODE.match(p.name))
    if not files:
        raise SeexError(f"{run_dir}/replay holds no episodes; give a pre-training run_dir whose "
                        "replay/ is kept")
    return files


def episode_index(path: Path) -> int:
    """Index ``i`` of ``replay/<i>-<length>.npz``."""
    return int(_EPISODE.match(path.name).group(1))


def choose_episodes(files: list[Path], episodes: int, skip_before: int,
                    action_repeat: int, until: int | None = None) -> list[Path]:
    """Up to ``episodes`` (0: all) evenly spaced files among those ending after frame
    ``skip_before`` (and, with ``until``, by frame ``until``; the episodes' frames are counted
    from the file lengths)."""
    lengths = np.array([int(_EPISODE.match(p.name).group(2)) for p in files])
    ends = np.cumsum((lengths - 1) * action_repeat)
    kept = [p for p, end in zip(files, ends, strict=True)
            if end > skip_before and (until is None or end <= until)]
    if not kept:
        window = f"after frame {skip_before}" + (f" and by frame {until}" if until else "")
        raise SeexError(f"no stored episode ends {window}; pass skip_seed=false to measure the "
                        "seed frames' episodes, or a wider window")
    if episodes and len(kept) > episodes:
        kept = [kept[i] for i in np.linspace(0, len(kept) - 1, episodes).round().astype(int)]
    return kept


def find_seed(env: Any, run_seed: int, index: int, first_image: np.ndarray,
              window: int) -> int:
    """The seed of stored episode ``index``: ``run_seed * 1_000_003 + j`` for the ``j`` nearest
    to ``index`` (within ``window``) whose reset image equals ``first_image``; ``index`` itself
    when none does (the replay check then reports the mismatch).

    With one environment the ``i``-th stored episode is the ``i``-th started one; with ``N``
    workers episodes finish out of order, so the stored index is only near the started one.
    """
    candidates = sorted(range(max(index - window, 0), index + window + 1),
                        key=lambda j: (abs(j - index), j))
    for j in candidates:
        obs, _ = env.reset(seed=episode_seed(run_seed, "pretrain", j))
        if np.array_equal(obs["image"], first_image):
            return episode_seed(run_seed, "pretrain", j)
    return episode_seed(run_seed, "pretrain", index)


def replay_episode(env: Any, seed: int, actions: np.ndarray,
                   images: np.ndarray | None = None) -> tuple[np.ndarray, float | None]:
    """Reset ``env`` with ``seed``, step it with ``actions[1:]`` (``actions[t] = a_{t-1}``).

    Returns:
        ``(states [L, S], mean absolute pixel difference to images [L, 64, 64, 3] or None)``.
    """
    obs, info = env.reset(seed=seed)
    states, differences = [info["state"]], [_difference(obs, images, 0)]
    for t in range(1, len(actions)):
        obs, _, terminated, truncated, info = env.step(np.asarray(actions[t], np.float32))
        states.append(info["state"])
        differences.append(_difference(obs, images, t))
        if (terminated or truncated) and t < len(actions) - 1:
            break  # the stored episode is longer than the replayed one: not the same episode
    difference = None if images is None else float(np.mean(differences))
    if images is not None and len(states) < len(actions):
        difference = float("inf")
    return np.asarray(states, np.float64), difference


def _difference(obs: dict, images: np.ndarray | None, t: int) -> float:
    if images is None:
        return 0.0
    return float(np.abs(obs["image"].astype(np.int16) - images[t].astype(np.int16)).mean())


def random_episode(env: Any, seed: int, length: int) -> tuple[np.ndarray, np.ndarray]:
    """States ``[<= length, S]`` of one episode of uniform random actions, and the actions
    taken ``[<= length - 1, A]``."""
    rng = np.random.default_rng(seed)
    space = env.action_space
    actions = rng.uniform(space.low, space.high, (length,) + space.shape).astype(np.float32)
    states = replay_episode(env, seed, actions)[0]
    return states, actions[1:len(states)]


def targets_episode(env: Any, seed: int, length: int, rng: np.random.Generator) -> np.ndarray:
    """States ``[<= length, S]`` of one toy episode driven by the scripted explorer
    :class:`seex.envs.toy.RandomTargets` (its targets drawn by ``rng``)."""
    from seex.envs.toy import RandomTargets

    policy = RandomTargets(rng, env.unwrapped.SPEED)
    _, info = env.reset(seed=seed)
    states = [info["state"]]
    for _ in range(length - 1):
        _, _, terminated, truncated, info = env.step(policy(info["state"]))
        states.append(info["state"])
        if terminated or truncated:
            break
    return np.asarray(states, np.float64)


def scripted_coverage(task: str, episodes: int = 30, seed: int = 0) -> dict[str, Any]:
    """A toy task's grid measures under scripted policies, ``episodes`` episodes each: uniform
    random actions (the baseline's seeds) with clipping and with reflecting walls, and the
    scripted explorer that heads for one random target after another (episode seeds 0, 1, …;
    targets from ``seed``)."""
    from seex.envs import make_env

    grid, far = grid_of(task), FAR_QUARTERS.get(task)
    if grid is None or domain_of(task) != "toy":
        raise SeexError(f"scripted coverage is measured on the toy tasks, not {task}")
    found = {}
    for boundary in ("clip", "reflect"):
        env = make_env(task, distractors="none", seed=0, boundary=boundary)
        found[f"random {boundary}"] = [random_episode(env, episode_seed(seed, "baseline", i),
                                                      env.episode_steps + 1)[0]
                                       for i in range(episodes)]
    env, rng = make_env(task, distractors="none", seed=0), np.random.default_rng(seed)
    found["random targets"] = [targets_episode(env, i, env.episode_steps + 1, rng)
                               for i in range(episodes)]
    out = {}
    for name, states in found.items():
        pooled = np.concatenate(states)
        out[name] = {"grid_coverage": grid.coverage(pooled), "grid_entropy": grid.entropy(pooled),
                     "wall_share": grid.wall_share(pooled),
                     "far_quarter": grid.far_quarter(states, far) if far else None}
    return out


# ------------------------------------------------------------------------------ the analysis
def run_coverage(run_dir: Path, episodes: int = 50, skip_seed: bool = True,
                 baseline: bool = True, bins: int = 20, k: int = 12, max_states: int = 10000,
                 seed: int = 0, progress: Callable[[str], None] = lambda text: None,
                 window: tuple[int, int] | None = None,
                 control: Path | None = None) -> dict[str, Any]:
    """Replay a pre-training run's episodes and measure their coverage (module docstring).

    Args:
        run_dir: the pre-training run directory.
        episodes: replayed episodes, evenly spaced (0: all).
        skip_seed: leave out the episodes collected entirely during the seed frames.
        baseline: also measure as many uniform-random-action episodes.
        bins: histogram bins.
        k: kNN neighbours.
        max_states: subsample of the kNN estimates.
        seed: seed of the subsample and of the baseline episodes.
        progress: called with a line of text now and then.
        window: ``(after, until)``: only the episodes ending after frame ``after`` and by
            frame ``until`` (``skip_seed`` is then ignored).
        control: the null control's run directory (the same task): its episodes, chosen in the
            same way, are measured as the set ``control`` and compared (``against_control``).
    """
    cfg, env, found = replayed(run_dir, episodes, skip_seed, window, progress)
    states = {"run": found["states"]}
    actions = {"run": np.concatenate(found["actions"])}
    if control is not None:
        other, other_env, kept = replayed(Path(control), episodes, skip_seed, window, progress)
        other_env.close()
        if other.task != cfg.task:
            raise SeexError(f"control={control} is a run on {other.task}, not {cfg.task}; give "
                            "the null control of the same task")
        states["control"] = kept["states"]
        actions["control"] = np.concatenate(kept["actions"])
        found["check"] += kept["check"]
    if baseline:
        progress(f"{len(found['states'])} episodes of random actions")
        randoms = [random_episode(env, episode_seed(seed, "baseline", i), len(s))
                   for i, s in enumerate(found["states"])]
        states["baseline"] = [r[0] for r in randoms]
        actions["baseline"] = np.concatenate([r[1] for r in randoms])
    env.close()
    verified = all(c["mean_abs_diff"] <= TOLERANCE for c in found["check"])
    result = {"analysis": "coverage", "run_dir": str(run_dir), "agent": cfg.agent.name,
              "task": cfg.task, "distractors": cfg.distractors,
              "boundary": cfg.get("boundary", "") or "clip", "frames": _frames(run_dir),
              "episodes_replayed": len(found["states"]), "skip_seed_frames": found["skip"],
              "until_frame": found["until"], "verified": verified,
              "control_dir": str(control) if control is not None else None,
              "replay_check": found["check"],
              **compare_coverage(states, bins, k, max_states, seed, grid_of(cfg.task),
                                 FAR_QUARTERS.get(cfg.task), actions)}
    if control is not None:
        result["against_control"] = against_control(result["run"], result["control"])
    return result


def replayed(run_dir: Path, episodes: int, skip_seed: bool, window: tuple[int, int] | None,
             progress: Callable[[str], None]) -> tuple[Any, Any, dict[str, Any]]:
    """Replay a run's chosen episodes (:func:`run_coverage`'s arguments).

    Returns:
        ``(config, env, found)``: ``found`` holds ``states`` and ``actions`` (one array per
        episode: ``[L, S]`` and the ``[L - 1, A]`` actions taken), ``check`` (the replay
        check), ``skip`` and ``until`` (the window of frames).
    """
    from omegaconf import OmegaConf

    from seex.envs import make_env, options_of

    if not (run_dir / "config.yaml").is_file():
        raise SeexError(f"{run_dir} has no config.yaml; give a seex pre-training run_dir")
    cfg = OmegaConf.load(run_dir / "config.yaml")
    env = make_env(cfg.task, distractors=cfg.distractors, seed=int(cfg.seed), render=cfg.render,
                   **options_of(cfg))
    repeat = int(getattr(env.unwrapped, "action_repeat", 1))
    skip = int(cfg.train.seed_frames) if skip_seed else 0
    until = None
    if window is not None:
        skip, until = window
    chosen = choose_episodes(replay_files(run_dir), episodes, skip, repeat, until)
    found: dict[str, Any] = {"states": [], "actions": [], "check": [], "skip": skip,
                             "until": until}
    for number, path in enumerate(chosen):
        progress(f"replaying {run_dir.name}/{path.name} ({number + 1}/{len(chosen)})")
        with np.load(path) as data:
            actions, images = data["action"], data["image"]
            stored = int(data[SEED_KEY]) if SEED_KEY in data.files else None
        index = episode_index(path)
        start = stored if stored is not None else find_seed(
            env, int(cfg.seed), index, images[0], int(cfg.get("envs", 1)))
        states, difference = replay_episode(env, start, actions, images)
        found["states"].append(states)
        found["actions"].append(np.asarray(actions[1:len(states)], np.float64))
        found["check"].append({"run_dir": str(run_dir), "episode": index, "seed": start,
                               "steps": len(states), "mean_abs_diff": difference})
    return cfg, env, found


def _frames(run_dir: Path) -> int | None:
    import json

    done = run_dir / "done.json"
    return json.loads(done.read_text()).get("frames") if done.is_file() else None
