"""Environments are seeded through gymnasium's ``reset(seed=)`` machinery (``np_random``)."""

import numpy as np
import pytest

from seex.envs import make_env


@pytest.mark.parametrize("task", ["toy_reach", "walker_walk"])
def test_reset_seeds_gymnasiums_generator(task):
    env = make_env(task, distractors="driving", seed=3, render="fast")
    assert env.np_random_seed == 3  # the constructor's seed, for a first reset without one
    first, _ = env.reset()
    again, _ = make_env(task, distractors="driving", seed=3, render="fast").reset(seed=3)
    np.testing.assert_array_equal(first["image"], again["image"])
    env.reset(seed=11)
    assert env.np_random_seed == 11
    # the same stream as NumPy's default generator of that seed, after the episode's one draw
    expected = np.random.default_rng(11)
    expected.integers(2**31)
    assert env.np_random.bit_generator.state == expected.bit_generator.state
    later, _ = env.reset()  # without a seed: the generator continues, a new episode
    assert not np.array_equal(later["image"], env.reset(seed=11)[0]["image"])
    env.close()
