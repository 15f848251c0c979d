"""The task table, make_env's argument checks, and the lightness of ``import seex.envs``."""

import subprocess
import sys

import pytest

from seex.envs import (
    EXPERT_SCORES,
    TASKS,
    EnvConfigError,
    UnknownDistractorsError,
    UnknownTaskError,
    domain_of,
    make_env,
)


def test_task_table():
    assert len(TASKS) == 14 and len(set(TASKS)) == 14
    assert set(EXPERT_SCORES) == set(TASKS)
    assert EXPERT_SCORES["walker_flip"] == 799 and EXPERT_SCORES["jaco_reach_top_right"] == 223
    domains = [domain_of(task) for task in TASKS]
    assert {d: domains.count(d) for d in set(domains)} == {
        "walker": 4, "quadruped": 4, "jaco": 4, "toy": 2}


def test_unknown_task_lists_tasks():
    with pytest.raises(UnknownTaskError, match="walker_walk.*toy_reach"):
        make_env("walker_jog", distractors="none")
    with pytest.raises(EnvConfigError, match="valid tasks"):
        domain_of("cheetah_run")


@pytest.mark.parametrize("distractors", ["drivnig", "kinetics", 3])
def test_unknown_distractor_set_lists_choices(distractors):
    with pytest.raises(UnknownDistractorsError, match="none, driving, random"):
        make_env("toy_reach", distractors=distractors)


def test_unknown_render_mode():
    with pytest.raises(EnvConfigError, match="paper, fast"):
        make_env("toy_reach", distractors="none", render="pretty")


def test_import_is_light():
    """``import seex.envs`` (and building toy_reach) must not pull MuJoCo, dm_control or torch."""
    code = ("import sys, seex.envs; from seex.envs import make_env; "
            "make_env('toy_reach', distractors='none').reset(seed=0); "
            "print(sorted(m for m in ('mujoco', 'dm_control', 'torch', 'av') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == "[]"
