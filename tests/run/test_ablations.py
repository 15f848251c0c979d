"""Every ablation preset changes what it claims and nothing else, and runs end to end."""

import json

import pytest
import torch
from omegaconf import OmegaConf

from seex.agent import make_agent
from seex.agent.config import AgentConfig
from seex.cli import main as seex
from seex.envs import make_env
from seex.run.hydra_app import CONFIG_DIR, compose
from seex.run.logger import read_metrics
from seex.run.rundir import differences as _differences

#: ablation → the exact config keys it changes (besides its recorded name)
CLAIMS = {
    "none": {},
    "no_separation": {"agent.name": "plan2explore"},
    "no_exo_rec": {"agent.world_model.exo_rec_scale": 0.0},
    "heads_2": {"agent.intrinsic.heads": 2},
    "heads_10": {"agent.intrinsic.heads": 10},
    "both_branch": {"agent.policy_input": "both"},
    "alpha_0.5": {"agent.world_model.exo_rec_scale": 0.5},
    "alpha_1": {"agent.world_model.exo_rec_scale": 1.0},
    "alpha_2": {"agent.world_model.exo_rec_scale": 2.0},
    "alpha_3": {"agent.world_model.exo_rec_scale": 3.0},
    "alpha_5": {"agent.world_model.exo_rec_scale": 5.0},
    "pda": {"augment.pretrain": True},
    "fda": {"augment.finetune": True},
    "pda_fda": {"augment.pretrain": True, "augment.finetune": True},
    "zero_actions": {"agent.world_model.zero_actions": True},
    "contingency": {"agent.world_model.contingency_scale": 1.0,
                    "agent.world_model.contingency_mask_scale": 1.0,
                    "agent.world_model.contingency_score": "pointwise",
                    "agent.world_model.endo_rec_scale": 0.1},
    "openloop": {"agent.world_model.openloop_scale": 1.0,
                 "agent.world_model.openloop_mask_scale": 0.01,
                 "agent.world_model.endo_rec_scale": 0.1},
    "exclusive": {"agent.world_model.mask_action_scale": 0.1,
                  "agent.world_model.endo_rec_scale": 0.1,
                  "agent.world_model.exo_adversary_scale": 1.0,
                  "agent.world_model.endo_kl_free": 0.0},
}


def _resolved(*overrides):
    return OmegaConf.to_container(compose("pretrain", ["preset=debug", *overrides]),
                                  resolve=True)


def test_every_ablation_file_is_claimed():
    assert sorted(p.stem for p in (CONFIG_DIR / "ablation").glob("*.yaml")) == sorted(CLAIMS)


@pytest.mark.parametrize("name", sorted(CLAIMS))
def test_ablation_changes_exactly_its_keys(name):
    base, changed = _resolved(), _resolved(f"ablation={name}")
    keys = set(_differences(base, changed)) - {"ablation_name", "run_dir"}
    assert keys == set(CLAIMS[name])
    for key, value in CLAIMS[name].items():
        assert OmegaConf.select(OmegaConf.create(changed), key) == value
    assert changed["ablation_name"] == name and f"-{name}-" in changed["run_dir"]


def _agent(name):
    cfg = compose("pretrain", ["preset=debug", "task=toy_reach", f"ablation={name}"])
    cfg.agent.domain = "toy"
    config = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(AgentConfig), cfg.agent))
    return make_agent(config, action_dim=2, device="cpu")


def _batch(agent, seed=0):
    generator = torch.Generator().manual_seed(seed)
    cfg = agent.config
    shape = (cfg.batch_size, cfg.batch_length)
    return {"image": torch.randint(0, 256, (*shape, 64, 64, 3), dtype=torch.uint8,
                                   generator=generator),
            "action": torch.rand(*shape, 2, generator=generator) * 2 - 1,
            "reward": torch.rand(*shape, generator=generator),
            "is_first": torch.zeros(shape, dtype=torch.bool),
            "is_terminal": torch.zeros(shape, dtype=torch.bool)}


def test_no_exo_rec_removes_the_term_and_alpha_scales_it():
    metrics = _agent("no_exo_rec").update(_batch(_agent("no_exo_rec")), reward="intrinsic")
    assert "wm/exo_rec" not in metrics
    assert "wm/exo_rec" in _agent("alpha_2").update(_batch(_agent("alpha_2")), reward="intrinsic")


def test_heads_change_the_ensemble_leading_dimension():
    sizes = {name: {p.shape[0] for p in _agent(name).intrinsic.heads.parameters()}
             for name in ("heads_2", "heads_10")}
    assert sizes == {"heads_2": {2}, "heads_10": {10}}


def test_both_branch_widens_the_actor_input():
    endo, both = _agent("alpha_1"), _agent("both_branch")
    first = lambda agent: next(agent.behavior.actor.parameters()).shape[-1]  # noqa: E731
    assert first(both) == first(endo) + both.world_model.exo.feat_size


def test_no_separation_is_one_branch():
    agent = _agent("no_separation")
    assert not hasattr(agent.world_model, "exo") or agent.world_model.branches == ("endo",)


@pytest.mark.parametrize("name", sorted(CLAIMS))
def test_every_ablation_runs_debug_updates(name):
    agent = _agent(name)
    for seed in range(2):
        metrics = agent.update(_batch(agent, seed), reward="intrinsic")
        assert all(torch.isfinite(torch.tensor(v)) for v in metrics.values())
    env = make_env("toy_reach", distractors="none", seed=0)
    obs, _ = env.reset(seed=0)
    action, _ = agent.act({"image": obs["image"][None], "is_first": [True]}, None, mode="eval")
    assert action.shape == (1, 2)


#: separation ablation → (extra pre-training overrides, its pre-training metrics, one of its
#: fine-tuning metrics)
SEPARATION_RUNS = {
    # the gate open from the start, so the mask term runs end to end at this tiny size
    "contingency": (["agent.world_model.contingency_gate=0"],
                    {"wm/contingency", "wm/contingency_mask", "wm/contingency_gate"},
                    "wm/contingency"),
    "openloop": ([], {"wm/openloop_recon", "wm/openloop_mask", "wm/openloop_mask_mean"},
                 "wm/openloop_recon"),
}


@pytest.mark.parametrize("name", sorted(SEPARATION_RUNS))
def test_separation_ablation_pretrains_finetunes_and_evaluates(tmp_path, name):
    extra, pretrain_keys, finetune_key = SEPARATION_RUNS[name]
    common = ["task=toy_reach", "distractors=driving", "preset=debug", "logger.progress=false",
              "logger.tensorboard=false"]
    pt, ft = tmp_path / "pt", tmp_path / "ft"
    assert seex(["pretrain", "agent=seex", f"ablation={name}", "frames=400", *extra,
                 f"run_dir={pt}", *common]) == 0
    keys = set().union(*read_metrics(pt))
    assert {f"pretrain/{key}" for key in pretrain_keys} <= keys
    assert seex(["finetune", f"snapshot={pt / 'snapshots' / 'snapshot_400.pt'}", "frames=300",
                 "train.eval_every=300", "train.eval_episodes=1", f"run_dir={ft}",
                 *common]) == 0
    assert f"finetune/{finetune_key}" in set().union(*read_metrics(ft))
    out = tmp_path / "eval.json"
    assert seex(["eval", f"snapshot={ft / 'snapshots' / 'snapshot_300.pt'}", "episodes=1",
                 f"out={out}"]) == 0
    assert len(json.loads(out.read_text())["returns"]) == 1
