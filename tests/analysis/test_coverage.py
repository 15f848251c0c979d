"""Coverage maths (histogram and kNN entropies against closed forms) and action replay."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from seex.analysis import coverage
from seex.envs import make_env
from seex.errors import SeexError


def test_histogram_entropy_of_uniform_and_constant_counts():
    assert coverage.entropy_of_counts(np.full(8, 5)) == pytest.approx(math.log(8))
    assert coverage.entropy_of_counts(np.array([0, 7, 0])) == 0.0
    values = np.repeat(np.arange(4) + 0.5, 10)  # 10 values in the middle of each of 4 bins
    assert coverage.histogram_entropy(values, 0.0, 4.0, 4) == pytest.approx(math.log(4))
    assert coverage.histogram_entropy(values, 0.0, 4.0, 1) == 0.0


def test_knn_distances_by_hand():
    x = np.array([[0.0], [1.0], [3.0], [7.0]])
    np.testing.assert_allclose(coverage.knn_distances(x, 1), [1, 1, 2, 4])
    np.testing.assert_allclose(coverage.knn_distances(x, 2, chunk=3), [3, 2, 3, 6])
    with pytest.raises(ValueError):
        coverage.knn_distances(x, 4)


@pytest.mark.parametrize("dims", [1, 2, 3])
def test_knn_entropy_of_a_gaussian(dims):
    x = np.random.default_rng(0).normal(size=(3000, dims))
    exact = 0.5 * dims * math.log(2 * math.pi * math.e)  # entropy of N(0, I_d) in nats
    assert coverage.knn_entropy(x, k=5) == pytest.approx(exact, abs=0.08)


def test_knn_entropy_of_a_uniform_square_and_its_scaling():
    x = np.random.default_rng(1).random((3000, 2))  # U([0, 1]²): entropy 0
    assert coverage.knn_entropy(x, k=5) == pytest.approx(0.0, abs=0.08)
    # scaling by 2 adds d * ln 2 nats
    assert coverage.knn_entropy(2 * x, k=5) - coverage.knn_entropy(x, k=5) == pytest.approx(
        2 * math.log(2), abs=1e-9)
    assert coverage.particle_entropy(2 * x, 5) > coverage.particle_entropy(x, 5) > 0


def test_wider_states_cover_more():
    rng = np.random.default_rng(2)
    narrow, wide = rng.normal(0, 0.1, (500, 2)), rng.normal(0, 1.0, (500, 2))
    result = coverage.compare_coverage({"run": wide, "baseline": narrow}, bins=10, k=5,
                                       max_states=300, seed=0)
    for key in ("histogram_entropy", "joint_entropy", "knn_entropy", "particle_entropy",
                "occupied"):
        assert result["run"][key] > result["baseline"][key], key
    assert result["run"]["knn_states"] == 300 and result["run"]["states"] == 500
    assert result["histogram_entropy_max"] == pytest.approx(math.log(10))


def test_constant_dimensions_are_left_out():
    x = np.random.default_rng(3).random((100, 3))
    x[:, 1] = 0.25  # e.g. toy_reach's fixed goal
    result = coverage.compare_coverage({"run": x}, bins=5, k=3, max_states=100, seed=0)
    assert result["dims"] == 3 and result["dims_used"] == [0, 2]
    assert np.isfinite(result["run"]["knn_entropy"])
    with pytest.raises(SeexError, match="no state dimension varies"):
        coverage.compare_coverage({"run": np.zeros((10, 2))}, bins=5, k=3, max_states=10,
                                  seed=0)



def test_grid_coverage_counts_the_cells_ever_visited():
    grid = coverage.GRIDS["toy"]
    low, high = grid.low[0], grid.high[0]
    assert (low, high) == (9 / 64, 54 / 64)  # the disc centre's whole range
    corner = np.array([[low, low, 0.7, 0.3]] * 50)  # 50 states in one cell (the goal: ignored)
    assert grid.coverage(corner) == 1 / 400
    side = np.linspace(low, high, 20, endpoint=False) + (high - low) / 40  # every cell centre
    xx, yy = np.meshgrid(side, side)
    every = np.stack([xx.ravel(), yy.ravel(), xx.ravel(), yy.ravel()], 1)
    assert grid.coverage(every) == 1.0
    beyond = np.array([[-1.0, 2.0, 0, 0], [low, high, 0, 0]])  # clipped into the edge cell
    assert grid.coverage(beyond) == 1 / 400
    assert grid.visited(beyond)[0, -1]
    result = coverage.compare_coverage({"run": every, "baseline": corner[:20] + 1e-4 * np.arange(
        20)[:, None]}, bins=5, k=3, max_states=500, seed=0, grid=grid)
    assert (result["run"]["grid_coverage"], result["baseline"]["grid_coverage"]) == (1.0, 1 / 400)
    assert result["grid"] == {"dims": ["x", "y"], "low": [low, low], "high": [high, high],
                              "cells": 20, "wall": 1 / 64, "entropy_max": math.log(400)}


def test_grid_entropy_wall_share_far_quarter_and_saturation_by_hand():
    grid = coverage.GRIDS["toy"]
    low, high = grid.low[0], grid.high[0]
    cell = (high - low) / 20
    mid = low + 10.5 * cell  # the centre of cell 10: the upper half
    # episode 1: 2 states on the top-left wall, 2 in the middle of the far quarter
    first = np.array([[low, low, 0, 0]] * 2 + [[mid, mid, 0, 0]] * 2)
    # episode 2: 4 states in the near quarter, one touching the right wall (within 1 px)
    second = np.array([[low + 5 * cell, low + 5 * cell, 0, 0]] * 3
                      + [[low + 5 * cell, high - 0.5 / 64, 0, 0]])
    assert grid.entropy(np.concatenate([first, second])) == pytest.approx(
        -(2 * 0.25 * math.log(0.25) + 3 / 8 * math.log(3 / 8) + 1 / 8 * math.log(1 / 8)))
    assert grid.entropy(first[:2]) == 0.0  # a body resting in one cell
    assert grid.wall_share(np.concatenate([first, second])) == 3 / 8
    assert grid.far_quarter([first, second], (True, True)) == 0.5
    assert grid.far_quarter([first, second], (False, False)) == 1.0
    assert coverage.GRIDS["walker"].wall_share(np.zeros((2, 24))) is None
    run_actions = np.array([[1.0, 0.0], [-1.0, 0.5], [0.995, 0.2], [0.0, 0.0]])
    control_actions = np.array([[1.0, 0.0], [0.2, 0.5]])
    result = coverage.compare_coverage(
        {"run": [first, second], "control": second + 1e-4 * np.arange(4)[:, None]},
        bins=5, k=2, max_states=100, seed=0, grid=grid, far=(True, True),
        actions={"run": run_actions, "control": control_actions})
    run, control = result["run"], result["control"]
    assert (run["grid_coverage"], run["wall_share"], run["far_quarter"]) == (4 / 400, 3 / 8, 0.5)
    assert control["far_quarter"] is None  # no episodes given: not measured
    assert run["saturated"] == 3 / 8 and control["saturated"] == 1 / 4
    assert run["action_mean_abs"] == pytest.approx(3.695 / 8)
    compared = coverage.against_control(run, control)
    assert compared["saturated"] == {"run": 3 / 8, "control": 1 / 4, "difference": 1 / 8}
    assert compared["grid_coverage"]["difference"] == pytest.approx(4 / 400 - 2 / 400)
    assert "far_quarter" not in compared


def test_walker_grid_reads_the_torso_height_and_angle():
    grid = coverage.grid_of("walker_walk")
    assert coverage.grid_of("toy_reach") is coverage.GRIDS["toy"]
    assert coverage.grid_of("quadruped_run") is None and coverage.grid_of("jaco_reach_top_left") \
        is None
    states = np.zeros((3, 24))
    angles = np.array([0.0, np.pi / 2, -3.0])
    states[:, 0], states[:, 1] = np.cos(angles), np.sin(angles)  # the torso's xx, xz
    states[:, 14] = [1.3, 0.1, 0.74]  # standing, lying, kneeling
    np.testing.assert_allclose(grid.position(states), np.stack([states[:, 14], angles], 1))
    visited = np.argwhere(grid.visited(states))
    # height cells of 0.075 m, angle cells of 2π / 20
    assert sorted(map(tuple, visited)) == [(1, 15), (9, 0), (17, 10)]

def test_choose_episodes_skips_seed_frames_and_spaces_evenly():
    files = [Path(f"{i:06d}-11.npz") for i in range(10)]  # 10 agent steps each
    # action repeat 2: episode i ends at frame 20 * (i + 1); seed frames 40 drop episodes 0, 1
    kept = coverage.choose_episodes(files, 0, skip_before=40, action_repeat=2)
    assert [coverage.episode_index(p) for p in kept] == list(range(2, 10))
    kept = coverage.choose_episodes(files, 3, skip_before=40, action_repeat=2)
    assert [coverage.episode_index(p) for p in kept] == [2, 6, 9]
    with pytest.raises(SeexError, match="seed"):
        coverage.choose_episodes(files, 0, skip_before=10_000, action_repeat=2)


def _recorded_episode(env, seed: int, steps: int):
    """Images and actions of an episode as replay stores them (``action[t] = a_{t-1}``)."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    images, actions = [obs["image"]], [np.zeros(2, np.float32)]
    for _ in range(steps):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, *_ = env.step(action)
        images.append(obs["image"])
        actions.append(action)
    return np.stack(images), np.stack(actions)


def test_replaying_stored_actions_reproduces_the_episode():
    env = make_env("toy_reach", distractors="driving", seed=0)
    images, actions = _recorded_episode(env, 17, 30)
    other = make_env("toy_reach", distractors="driving", seed=99)  # a fresh env, another seed
    states, difference = coverage.replay_episode(other, 17, actions, images)
    assert difference == 0.0 and states.shape == (31, 4)
    _, wrong = coverage.replay_episode(other, 18, actions, images)  # another episode seed
    assert wrong > coverage.TOLERANCE
    shuffled = actions.copy()
    shuffled[1:] = -shuffled[1:]
    _, drifted = coverage.replay_episode(other, 17, shuffled, images)
    assert drifted > 0.0


def test_find_seed_looks_near_the_stored_index():
    env = make_env("toy_reach", distractors="driving", seed=0)
    images, _ = _recorded_episode(env, 5 * 1_000_003 + 12, 1)  # run seed 5, started 12th
    assert coverage.find_seed(env, 5, 10, images[0], window=2) == 5 * 1_000_003 + 12
    assert coverage.find_seed(env, 5, 10, images[0], window=1) == 5 * 1_000_003 + 10


def test_toy_explore_separates_random_actions_from_an_explorer():
    """30 episodes of random actions (the analysis's own baseline) visit at most 35 % of the
    20 × 20 grid of toy_explore; a scripted explorer that heads for random targets, one after
    the other, at least 90 % (the table of docs/environments.md: bench/toy_explore.py)."""
    found = coverage.scripted_coverage("toy_explore", episodes=30)
    randoms, explorer = found["random clip"], found["random targets"]
    assert randoms["grid_coverage"] <= 0.35 and explorer["grid_coverage"] >= 0.9, found
    assert randoms["far_quarter"] < 0.2 and explorer["far_quarter"] > 0.8
