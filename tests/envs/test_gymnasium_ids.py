"""``gymnasium.make("seex/<task>-v0", ...)``: every task registered, gymnasium's env checker passes
on one task of each domain, and the IDs cost no MuJoCo or torch import until an env is built."""

import json
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from seex.envs import TASKS, EnvConfigError, env_id


def test_every_task_has_an_id():
    ids = {spec.id for spec in gymnasium.registry.values() if spec.namespace == "seex"}
    assert ids == {f"seex/{task}-v0" for task in TASKS}
    assert env_id("walker_walk") == "seex/walker_walk-v0"


@pytest.mark.parametrize("task, render", [("toy_reach", "paper"), ("walker_walk", "fast"),
                                          ("jaco_reach_top_left", "fast")])
def test_env_checker_passes_with_distractors_and_agent_mask(task, render):
    env = gymnasium.make(env_id(task), distractors="driving", render=render,
                         render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    from_gymnasium = [str(w.message) for w in caught if "gymnasium" in w.filename]
    assert from_gymnasium == []
    obs, info = env.reset(seed=0)
    obs, _, _, _, info = env.step(env.action_space.sample())
    assert obs["image"].shape == (64, 64, 3) and obs["image"].dtype == np.uint8
    assert info["agent_mask"].shape == (64, 64) and info["agent_mask"].dtype == np.bool_
    assert info["agent_mask"].any()
    assert np.array_equal(env.render(), obs["image"])
    source = env.unwrapped.source
    assert source is not None and source.name == "driving"
    env.close()


def test_options_reach_the_task_and_bad_ones_are_named():
    env = gymnasium.make("seex/toy_reach-v0", distractors="none", lookalike="random", seed=3)
    assert env.unwrapped.lookalike == "random" and env.unwrapped.source is None
    with pytest.raises(EnvConfigError, match="render_mode"):
        gymnasium.make("seex/toy_reach-v0", render_mode="human")
    with pytest.raises(EnvConfigError, match="none, driving, random"):
        gymnasium.make("seex/toy_reach-v0", distractors="drivng")


LIGHT = """
import json, sys
import gymnasium
env = gymnasium.make("seex.envs:seex/toy_reach-v0", distractors="none")
obs, info = env.reset(seed=0)
print(json.dumps({"mask": bool(info["agent_mask"].any()),
                  "heavy": sorted(m for m in ("mujoco", "dm_control", "torch") if m in sys.modules),
                  "ids": sum(spec.namespace == "seex" for spec in gymnasium.registry.values())}))
"""


def test_module_prefixed_id_needs_no_import_and_stays_light():
    done = subprocess.run([sys.executable, "-c", LIGHT], capture_output=True, text=True,
                          check=True, timeout=120)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == {"mask": True, "heavy": [], "ids": len(TASKS)}
