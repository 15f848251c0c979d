"""Aggregate statistics of normalised scores: URLB's mean ± standard error and rliable's IQM,
stratified-bootstrap confidence intervals and probability of improvement.

Scores are grouped by task: ``{task: array of per-run scores}`` (one run = one seed). Tasks may
have different numbers of runs.

* :func:`mean_stderr`: mean and standard error ``std(ddof=1) / sqrt(n)`` of one task's runs
  (URLB's statistic; the error is undefined, ``nan``, for a single run).
* :func:`domain_mean_stderr`: the mean over tasks of the task means, with the standard error of
  that mean of independent task means, ``sqrt(Σ se_t²) / T``.
* :func:`iqm`: interquartile mean of all runs of all tasks pooled — the mean of the values left
  after dropping ``floor(n / 4)`` from each end of the sorted ``n`` values (``scipy.stats.
  trim_mean(x, 0.25)``, which rliable's ``aggregate_iqm`` calls).
* :func:`probability_of_improvement`: ``P(X > Y)`` of Agarwal et al. (2021): for each task the
  Mann–Whitney statistic ``P(x > y) + ½ P(x = y)`` over all run pairs, averaged over the tasks
  both methods have.
* :func:`stratified_bootstrap`: percentile confidence intervals from resampling the runs of each
  task with replacement, independently per task (rliable's ``StratifiedBootstrap`` with its
  default percentile method).

Why not rliable itself: ``rliable==1.2.0`` (the latest release) needs ``arch<8``; with numpy 2
pip resolves ``arch 7.2`` + ``pandas 3``, and ``import arch`` then fails
(``deprecate_kwarg() missing 1 required positional argument``). It works only with an extra
``pandas<3`` pin and brings pandas, statsmodels, seaborn and arch for two functions that take a
few lines of NumPy. ``tests/analysis/test_aggregate.py`` checks these functions against numbers
recorded from rliable (the command that made them is in the test) and against hand-computed values.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

#: A statistic on bootstrap resamples: per-task arrays ``[R, n_t]`` → values ``[R]``.
Statistic = Callable[[Sequence[np.ndarray]], np.ndarray]


def mean_stderr(values: Sequence[float]) -> tuple[float, float]:
    """Mean and standard error (``std(ddof=1) / sqrt(n)``; ``nan`` for fewer than 2 values).

    Raises:
        ValueError: for no values.
    """
    x = np.asarray(values, np.float64)
    if x.size == 0:
        raise ValueError("mean_stderr of no values")
    se = float(x.std(ddof=1) / np.sqrt(x.size)) if x.size > 1 else float("nan")
    return float(x.mean()), se


def frame_curve(points: Mapping[int, Sequence[float]]) -> dict[str, list]:
    """A curve over runs from ``{frame: [one value per run]}``: ``frames`` (sorted), ``mean``,
    ``std`` (``ddof=1``; 0 for one run) and ``n`` at each frame."""
    frames = sorted(points)
    return {"frames": frames, "mean": [float(np.mean(points[f])) for f in frames],
            "std": [float(np.std(points[f], ddof=1)) if len(points[f]) > 1 else 0.0
                    for f in frames],
            "n": [len(points[f]) for f in frames]}


def domain_mean_stderr(by_task: Mapping[str, Sequence[float]]) -> tuple[float, float]:
    """Mean over tasks of the task means and its standard error ``sqrt(Σ se_t²) / T``.

    The error is ``nan`` when any task has a single run.
    """
    stats = [mean_stderr(v) for v in by_task.values()]
    means, errors = np.array([m for m, _ in stats]), np.array([e for _, e in stats])
    return float(means.mean()), float(np.sqrt(np.square(errors).sum()) / len(stats))


def iqm(values: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: drop ``floor(n / 4)`` values from each end, average the rest.

    Args:
        values: scores; with ``axis=None`` all of them are pooled.
        axis: the axis to reduce (``-1`` for bootstrap resamples ``[R, n]``).
    """
    x = np.asarray(values, np.float64)
    if axis is None:
        x, axis = x.reshape(-1), -1
    x = np.sort(x, axis=axis)
    n = x.shape[axis]
    cut = n // 4
    kept = np.take(x, np.arange(cut, n - cut), axis=axis)
    out = kept.mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def pooled_iqm(samples: Sequence[np.ndarray]) -> np.ndarray:
    """IQM of all tasks' runs pooled, per resample: ``[R, n_t]`` each → ``[R]``."""
    return iqm(np.concatenate([np.asarray(s, np.float64) for s in samples], axis=-1), axis=-1)


def pooled_mean(samples: Sequence[np.ndarray]) -> np.ndarray:
    """Mean of all tasks' runs pooled, per resample: ``[R, n_t]`` each → ``[R]``."""
    return np.concatenate([np.asarray(s, np.float64) for s in samples], axis=-1).mean(-1)


def improvement_pairs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Mann–Whitney ``P(x > y) + ½ P(x = y)`` over all pairs.

    Shapes: ``x [..., n]`` and ``y [..., m]`` → ``[...]``.
    """
    x, y = np.asarray(x, np.float64)[..., :, None], np.asarray(y, np.float64)[..., None, :]
    return ((x > y) + 0.5 * (x == y)).mean((-2, -1))


def probability_of_improvement(x_by_task: Mapping[str, Sequence[float]],
                               y_by_task: Mapping[str, Sequence[float]]) -> float:
    """``P(X > Y)``: the per-task Mann–Whitney statistic averaged over the shared tasks.

    Raises:
        ValueError: when the two methods share no task.
    """
    tasks = shared_tasks(x_by_task, y_by_task)
    return float(np.mean([improvement_pairs(x_by_task[t], y_by_task[t]) for t in tasks]))


def shared_tasks(x_by_task: Mapping[str, Sequence[float]],
                 y_by_task: Mapping[str, Sequence[float]]) -> list[str]:
    """The tasks both methods have, sorted; raises ``ValueError`` if there are none."""
    tasks = sorted(set(x_by_task) & set(y_by_task))
    if not tasks:
        raise ValueError(f"no shared task between {sorted(x_by_task)} and {sorted(y_by_task)}")
    return tasks


def resample(samples: Sequence[np.ndarray], reps: int,
             rng: np.random.Generator) -> list[np.ndarray]:
    """Stratified resamples: each array ``[n_t]`` → ``[reps, n_t]`` drawn with replacement."""
    out = []
    for sample in samples:
        x = np.asarray(sample, np.float64)
        out.append(x[rng.integers(0, x.size, size=(reps, x.size))])
    return out


def stratified_bootstrap(samples: Sequence[np.ndarray], statistic: Statistic, reps: int = 2000,
                         confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """Point estimate and percentile confidence interval of ``statistic``.

    Args:
        samples: one array of run scores per stratum (task).
        statistic: maps per-stratum arrays ``[R, n_t]`` to ``[R]`` values.
        reps: bootstrap resamples.
        confidence: interval coverage (0.95 → the 2.5th and 97.5th percentiles).
        seed: seed of the resampling.

    Returns:
        ``(point, low, high)``; the point estimate is the statistic on the data itself.
    """
    if reps <= 0 or not 0 < confidence < 1:
        raise ValueError(f"need reps > 0 and 0 < confidence < 1, got {reps}, {confidence}")
    point = float(statistic([np.asarray(s, np.float64)[None] for s in samples])[0])
    values = statistic(resample(samples, reps, np.random.default_rng(seed)))
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(values, [tail, 100 - tail])
    return point, float(low), float(high)


def iqm_interval(by_task: Mapping[str, Sequence[float]], reps: int = 2000,
                 confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """IQM of the pooled runs with its stratified-bootstrap interval ``(point, low, high)``."""
    return stratified_bootstrap([by_task[t] for t in sorted(by_task)], pooled_iqm, reps,
                                confidence, seed)


def mean_interval(by_task: Mapping[str, Sequence[float]], reps: int = 2000,
                  confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """Mean of the pooled runs with its stratified-bootstrap interval ``(point, low, high)``."""
    return stratified_bootstrap([by_task[t] for t in sorted(by_task)], pooled_mean, reps,
                                confidence, seed)


def improvement_interval(x_by_task: Mapping[str, Sequence[float]],
                         y_by_task: Mapping[str, Sequence[float]], reps: int = 2000,
                         confidence: float = 0.95,
                         seed: int = 0) -> tuple[float, float, float]:
    """``P(X > Y)`` with its interval; both methods' runs are resampled within each task."""
    tasks = shared_tasks(x_by_task, y_by_task)
    samples = [x_by_task[t] for t in tasks] + [y_by_task[t] for t in tasks]

    def statistic(parts: Sequence[np.ndarray]) -> np.ndarray:
        xs, ys = parts[:len(tasks)], parts[len(tasks):]
        return np.mean([improvement_pairs(x, y) for x, y in zip(xs, ys, strict=True)], axis=0)

    return stratified_bootstrap(samples, statistic, reps, confidence, seed)
