"""Golden numbers for the aggregates: mean ± s.e., IQM, stratified bootstrap, P(X > Y)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seex.analysis import aggregate


def test_mean_stderr_by_hand():
    mean, se = aggregate.mean_stderr([1.0, 2.0, 3.0, 4.0])
    # std(ddof=1) = sqrt(((1.5² + 0.5²) * 2) / 3) = sqrt(5/3); se = that / 2
    assert mean == 2.5
    assert se == pytest.approx(math.sqrt(5 / 3) / 2)


def test_single_run_has_no_standard_error():
    mean, se = aggregate.mean_stderr([0.7])
    assert mean == 0.7 and math.isnan(se)
    with pytest.raises(ValueError):
        aggregate.mean_stderr([])


def test_domain_mean_is_the_mean_of_task_means():
    # task means 2 and 6 (not the pooled mean of 5 values, 4.8); se_a = 1, se_b = 2/sqrt(3)
    mean, se = aggregate.domain_mean_stderr({"a": [1.0, 3.0], "b": [4.0, 6.0, 8.0]})
    assert mean == 4.0
    assert se == pytest.approx(math.sqrt(1.0 + 4.0 / 3.0) / 2)


@pytest.mark.parametrize("values, expected", [
    ([1, 2, 3, 4, 5, 6, 7, 8], 4.5),          # drop 2 per end: mean(3, 4, 5, 6)
    ([1, 2, 3, 1000], 2.5),                   # the outlier is trimmed
    ([5, 1, 3], 3.0),                         # n < 4: nothing trimmed, plain mean
    ([0, 0, 0, 0, 10, 10, 10, 100], 5.0),     # unsorted input is sorted first
    ([1, 2, 3, 4, 100], 3.0),                 # n = 5: drop 1 per end
])
def test_iqm_on_known_arrays(values, expected):
    assert aggregate.iqm(np.asarray(values, float)) == pytest.approx(expected)


def test_iqm_pools_tasks_and_reduces_resamples():
    matrix = np.array([[1.0, 100.0], [2.0, 3.0], [4.0, 5.0], [6.0, 7.0]])  # 8 values pooled
    assert aggregate.iqm(matrix) == pytest.approx(4.5)  # sorted 1..7,100: mean(3, 4, 5, 6)
    rows = aggregate.iqm(np.array([[1, 2, 3, 1000], [4, 4, 4, 4]], float), axis=-1)
    np.testing.assert_allclose(rows, [2.5, 4.0])


def test_probability_of_improvement_on_constructed_scores():
    x = {"a": [3.0, 5.0], "b": [0.0], "only_x": [9.0]}
    y = {"a": [1.0, 4.0], "b": [0.0]}
    # task a: 3>1, 3<4, 5>1, 5>4 → 3/4; task b: a tie → 1/2; only_x is not shared
    assert aggregate.probability_of_improvement(x, y) == pytest.approx((0.75 + 0.5) / 2)
    assert aggregate.probability_of_improvement(y, x) == pytest.approx((0.25 + 0.5) / 2)
    better = {"a": [2.0, 3.0]}
    assert aggregate.probability_of_improvement(better, {"a": [0.0, 1.0]}) == 1.0
    with pytest.raises(ValueError, match="no shared task"):
        aggregate.probability_of_improvement({"a": [1.0]}, {"b": [1.0]})


def test_bootstrap_interval_of_a_two_point_sample():
    # resampled means of [0, 1] are 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4
    point, low, high = aggregate.mean_interval({"t": [0.0, 1.0]}, reps=4000, seed=1)
    assert (point, low, high) == (0.5, 0.0, 1.0)
    point, low, high = aggregate.mean_interval({"t": [0.0, 1.0]}, reps=4000, confidence=0.4,
                                               seed=1)
    assert (low, high) == (0.5, 0.5)  # the 30th and 70th percentiles fall on 0.5


def test_bootstrap_is_stratified_by_task():
    # each resample keeps 3 runs of each task, so the pooled mean never moves; resampling
    # the 6 pooled values instead would spread it between 0 and 1
    scores = {"a": [1.0, 1.0, 1.0], "b": [0.0, 0.0, 0.0]}
    assert aggregate.mean_interval(scores, reps=500) == (0.5, 0.5, 0.5)
    assert aggregate.iqm_interval(scores, reps=500) == (0.5, 0.5, 0.5)


def test_bootstrap_is_seeded_and_brackets_the_point():
    rng = np.random.default_rng(0)
    scores = {t: rng.random(5) for t in "abcd"}
    first = aggregate.iqm_interval(scores, reps=300, seed=3)
    assert first == aggregate.iqm_interval(scores, reps=300, seed=3)
    assert first != aggregate.iqm_interval(scores, reps=300, seed=4)
    point, low, high = first
    assert low <= point <= high and low < high
    with pytest.raises(ValueError):
        aggregate.iqm_interval(scores, reps=0)


def test_improvement_interval_of_separated_and_identical_methods():
    x, y = {"a": [2.0, 3.0, 4.0], "b": [5.0, 6.0]}, {"a": [0.0, 1.0], "b": [1.0, 2.0, 3.0]}
    assert aggregate.improvement_interval(x, y, reps=200) == (1.0, 1.0, 1.0)
    point, low, high = aggregate.improvement_interval(x, x, reps=500)
    assert point == 0.5 and low < 0.5 < high


def test_agrees_with_rliable_golden_numbers():
    """rliable's numbers on these scores, recorded with rliable 1.2.0 (arch 7.2, pandas 2.3,
    numpy 2.4; rliable is not a dependency, see seex/analysis/aggregate.py) by::

        import numpy as np
        from rliable import library as rly, metrics
        rng = np.random.default_rng(3)
        a, b = rng.random((7, 4)), rng.random((7, 4)) + 0.15  # [runs, tasks]
        metrics.aggregate_iqm(a), metrics.aggregate_iqm(b)
        metrics.probability_of_improvement(b, a)
        for name, f in (("iqm", metrics.aggregate_iqm), ("mean", metrics.aggregate_mean)):
            rly.get_interval_estimates({"a": a}, lambda x: np.array([f(x)]), reps=50000,
                                       random_state=np.random.RandomState(0))
        rly.get_interval_estimates({"b,a": (b, a)}, metrics.probability_of_improvement,
                                   reps=50000, random_state=np.random.RandomState(0))

    The point estimates are exact; the intervals come from other random resamples, so they
    agree to the bootstrap's Monte-Carlo error (≈ 0.001 at 5000 resamples).
    """
    rng = np.random.default_rng(3)
    a, b = rng.random((7, 4)), rng.random((7, 4)) + 0.15  # [runs, tasks]
    tasks = lambda m: {i: m[:, i] for i in range(m.shape[1])}  # noqa: E731
    assert aggregate.iqm(a) == pytest.approx(0.48043421587838847, abs=1e-12)
    assert aggregate.iqm(b) == pytest.approx(0.7047802868091296, abs=1e-12)
    assert aggregate.probability_of_improvement(tasks(b), tasks(a)) == pytest.approx(
        0.693877551020408, abs=1e-12)
    golden = {aggregate.iqm_interval: (0.3635679653295811, 0.6088352050333876),
              aggregate.mean_interval: (0.3894243934321883, 0.5819827256481269)}
    for interval, (low, high) in golden.items():
        _, ours_low, ours_high = interval(tasks(a), reps=5000)
        assert (ours_low, ours_high) == pytest.approx((low, high), abs=0.005), interval
    point, low, high = aggregate.improvement_interval(tasks(b), tasks(a), reps=5000)
    assert point == pytest.approx(0.693877551020408, abs=1e-12)
    assert (low, high) == pytest.approx((0.5510204081632653, 0.8265306122448979), abs=0.005)
