"""Re-using a run directory: an option added to seex since the run was made is no difference
at its default, and a real difference is still refused."""

import pytest
import torch
from omegaconf import OmegaConf

from seex.errors import SeexError
from seex.run.config import SCHEMAS
from seex.run.rundir import differences, prepare


def _schema(kind="pretrain"):
    return OmegaConf.to_container(OmegaConf.structured(SCHEMAS[kind]))


def test_an_option_added_since_the_run_is_no_difference_at_its_default(tmp_path):
    resolved, saved = _schema(), _schema()
    resolved["run_dir"] = saved["run_dir"] = str(tmp_path)
    del saved["agent"]["intrinsic"]["knn_memory_mb"]  # a run made before the option existed
    OmegaConf.save(OmegaConf.create(saved), tmp_path / "config.yaml")
    assert prepare(tmp_path, resolved, "pretrain") == "resume"
    resolved["agent"]["intrinsic"]["knn_memory_mb"] = 64  # not the run's behaviour
    with pytest.raises(SeexError, match=r"differs in: agent\.intrinsic\.knn_memory_mb"):
        prepare(tmp_path, resolved, "pretrain")


def test_an_option_that_came_with_a_new_behaviour_is_its_former_default_in_older_runs(tmp_path):
    resolved, saved = _schema(), _schema()
    resolved["run_dir"] = saved["run_dir"] = str(tmp_path)
    del saved["agent"]["behavior"]["actor_dist"]  # ran with the tanh-squashed actor
    OmegaConf.save(OmegaConf.create(saved), tmp_path / "config.yaml")
    assert resolved["agent"]["behavior"]["actor_dist"] == "trunc_normal"  # today's default
    with pytest.raises(SeexError, match=r"differs in: agent\.behavior\.actor_dist"):
        prepare(tmp_path, resolved, "pretrain")
    resolved["agent"]["behavior"]["actor_dist"] = "tanh_normal"
    assert prepare(tmp_path, resolved, "pretrain") == "resume"


def test_differences_without_defaults_and_volatile_keys():
    assert differences({"a": {"b": 1}}, {"a": {"b": 2}}) == ["a.b"]
    assert differences({"a": 1}, {"a": 1, "new": 0}) == ["new"]  # no schema: a difference
    assert differences({"a": 1}, {"a": 1, "new": 0}, defaults={"new": 0}) == []
    assert differences({"device": "cpu"}, {"device": "cuda"}) == []


def _older_agent():
    """A pre-training config's agent section from before the options that changed behaviour."""
    agent = _schema()["agent"]
    del agent["behavior"]["actor_dist"], agent["intrinsic"]["head_loss"]
    del agent["intrinsic"]["head_activation"]
    return agent


def test_an_older_snapshot_builds_the_agent_it_was_trained_as():
    from seex.envs import make_env
    from seex.run.snapshot import build_agent

    env = make_env("toy_reach")
    agent = build_agent({**_older_agent(), "name": "plan2explore"}, env, "cpu")
    assert agent.config.behavior.actor_dist == "tanh_normal"
    assert agent.config.intrinsic.head_loss == "mse"
    assert agent.config.intrinsic.head_activation == "elu"
    assert agent.intrinsic.heads.activation is torch.nn.functional.elu
    today = build_agent({**_schema()["agent"], "name": "plan2explore"}, env, "cpu")
    assert today.config.behavior.actor_dist == "trunc_normal"
    assert today.intrinsic.heads.activation is torch.nn.functional.relu


def test_a_snapshot_whose_image_size_differs_from_the_environment_is_refused():
    from seex.envs import make_env
    from seex.run.snapshot import build_agent

    agent = {**_schema()["agent"], "name": "dreamer"}
    agent["world_model"]["image_size"] = 80
    with pytest.raises(SeexError, match="image_size=80 does not match the environment's 64 × 64 "
                                        "images .*leave agent.world_model.image_size at 64"):
        build_agent(agent, make_env("toy_reach"), "cpu")


def test_fine_tuning_an_older_snapshot_keeps_its_behaviour_unless_told_otherwise():
    from types import SimpleNamespace

    from seex.run.commands import finetune_config

    cfg = OmegaConf.create(_schema("finetune"))
    source = SimpleNamespace(agent=OmegaConf.create(_older_agent()), distractors="none",
                             augment=SimpleNamespace(finetune=False), ablation_name="none",
                             frame=100, seed=0, task="toy_reach")
    cfg.snapshot, cfg.task = "/x/run/snapshots/snapshot_100.pt", "toy_reach"
    merged = finetune_config(cfg, source)
    assert merged.agent.behavior.actor_dist == "tanh_normal"
    assert merged.agent.intrinsic.head_activation == "elu"
    cfg.agent.behavior.actor_dist = "trunc_normal"
    merged = finetune_config(cfg, source, ["agent.behavior.actor_dist=trunc_normal"])
    assert merged.agent.behavior.actor_dist == "trunc_normal"


def test_fine_tuning_takes_the_walls_of_the_pre_training_run_unless_given():
    from seex.run.commands import finetune_config

    def given(**options):
        cfg = OmegaConf.create(_schema("finetune"))
        cfg.snapshot, cfg.task = "/x/run/snapshots/snapshot_100.pt", "toy_explore"
        for key, value in options.items():
            cfg[key] = value
        return cfg

    source = OmegaConf.create({**_schema(), "boundary": "reflect", "frame": 100,
                               "task": "toy_explore"})
    assert finetune_config(given(), source).boundary == "reflect"
    assert finetune_config(given(boundary="clip"), source).boundary == "clip"
    del source["boundary"]  # a run made before the option: the default walls
    assert finetune_config(given(), source).boundary == ""
