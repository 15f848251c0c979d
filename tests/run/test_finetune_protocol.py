"""Fine-tuning continues the pre-training run: its update counter, fresh episodes, and the
options given on its own command line (toy_reach, debug preset)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from seex.agent import load_agent_config, make_agent
from seex.cli import main
from seex.replay import SEED_KEY
from seex.run import loop
from seex.run.logger import read_metrics
from seex.run.snapshot import Snapshot, open_snapshot, transfer
from tests.test_world_model import ACTIONS, fake_batch

QUIET = ["logger.progress=false", "logger.tensorboard=false"]
#: pre-training makes 20 updates at the debug preset (400 frames, 200 seed frames, every 10),
#: fine-tuning 10: Exo-Rec starts after 12, so only a counter that carries over has it on
DELAY = "agent.world_model.separation_delay=12"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("protocol")
    pretrain, finetune = root / "pt", root / "ft"
    assert main(["pretrain", "agent=seex", "task=toy_reach", "distractors=none", "preset=debug",
                 "frames=400", "snapshots=[]", DELAY, "agent.optim.actor_lr=0.001",
                 f"run_dir={pretrain}", *QUIET]) == 0
    snapshot = pretrain / "snapshots" / "snapshot_400.pt"
    # 8e-05 is the preset's (and the default's) actor learning rate: given here, it must win
    assert main(["finetune", f"snapshot={snapshot}", "task=toy_reach", "frames=300",
                 "train.eval_every=300", "train.eval_episodes=1", "agent.optim.actor_lr=8e-05",
                 f"run_dir={finetune}", *QUIET]) == 0
    return pretrain, finetune


def _seeds(run_dir) -> set[int]:
    found = set()
    for path in (run_dir / "replay").glob("*.npz"):
        with np.load(path) as data:
            found.add(int(data[SEED_KEY]))
    return found


def test_finetuning_episodes_have_their_own_seeds(runs):
    pretrain, finetune = runs
    before, after = _seeds(pretrain), _seeds(finetune)
    assert len(before) == 4 and len(after) == 3
    assert before.isdisjoint(after)
    assert after == {loop.episode_seed(0, "finetune", i) for i in range(3)}


def test_the_update_counter_carries_over(runs):
    pretrain, finetune = runs
    first = [m for m in read_metrics(pretrain) if any(k.endswith("exo_rec_unweighted")
                                                       or k.endswith("wm/exo_rec") for k in m)]
    assert "pretrain/wm/exo_rec_unweighted" in first[0]  # Exo-Rec off before the delay
    tuned = [m for m in read_metrics(finetune) if any("wm/exo_rec" in k for k in m)]
    assert tuned and all("finetune/wm/exo_rec" in m for m in tuned)
    assert not any("finetune/wm/exo_rec_unweighted" in m for m in tuned)
    snapshot = open_snapshot(finetune / "snapshots" / "snapshot_300.pt")
    assert int(snapshot.weights["updates"]) == 20 + 10


def test_options_given_to_finetune_win_over_the_snapshot(runs):
    pretrain, finetune = runs
    assert OmegaConf.load(pretrain / "config.yaml").agent.optim.actor_lr == 0.001
    tuned = OmegaConf.load(finetune / "config.yaml").agent
    assert tuned.optim.actor_lr == 8e-05
    assert tuned.world_model.separation_delay == 12  # not given: the snapshot's


def test_transfer_copies_the_counter_that_drives_the_schedules(tmp_path):
    config = load_agent_config("debug", "seex", "toy", ["world_model.separation_delay=5"])
    torch.manual_seed(0)
    source = make_agent(config, ACTIONS)
    source.updates.fill_(7)
    weights = {k: v for k, v in source.state_dict().items() if not k.startswith("optim.")}
    snapshot = Snapshot(path=tmp_path / "s.pt", weights=weights, config=None)
    fresh, tuned = make_agent(config, ACTIONS), make_agent(config, ACTIONS)
    transfer(tuned, snapshot)
    assert int(tuned.updates) == 7
    assert "wm/exo_rec_unweighted" in fresh.update(fake_batch(), reward="extrinsic")
    assert "wm/exo_rec" in tuned.update(fake_batch(), reward="extrinsic")


def test_each_job_of_a_finetune_sweep_gets_its_own_options(runs, tmp_path):
    snapshot = runs[0] / "snapshots" / "snapshot_400.pt"
    assert main(["finetune", "-m", f"snapshot={snapshot}", "task=toy_reach", "frames=200",
                 "train.eval_episodes=1", "agent.optim.actor_lr=8e-05,0.002",
                 f"run_dir={tmp_path}/lr" + "${agent.optim.actor_lr}",
                 f"hydra.sweep.dir={tmp_path}/sweep", *QUIET]) == 0  # its multirun.yaml
    rates = {path.parent.name: OmegaConf.load(path).agent.optim.actor_lr
             for path in tmp_path.glob("*/config.yaml")}
    assert rates == {"lr8e-05": 8e-05, "lr0.002": 0.002}
