"""``load_agent_config`` merges the config groups in the order of the command line's defaults
list (``seex/configs/pretrain.yaml``): both give the same agent."""

import pytest
from omegaconf import OmegaConf

from seex.agent.config import AgentConfig, group_order, load_agent_config
from seex.run.hydra_app import compose

COMBINATIONS = [("icm", "small", "heads_10"), ("seex", "debug", "no_separation"),
                ("diayn", "paper", "none"), ("seex", "small", "exclusive")]


def test_the_order_is_read_from_the_defaults_list():
    assert group_order() == ["agent", "preset", "ablation"]


@pytest.mark.parametrize(("agent", "preset", "ablation"), COMBINATIONS)
def test_load_agent_config_merges_like_the_command_line(agent, preset, ablation):
    cfg = compose("pretrain", [f"agent={agent}", f"preset={preset}", f"ablation={ablation}",
                               "agent.behavior.horizon=7"])
    expected = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(AgentConfig), cfg.agent))
    loaded = load_agent_config(preset, agent, "walker", ["behavior.horizon=7"], ablation=ablation)
    assert loaded == expected
