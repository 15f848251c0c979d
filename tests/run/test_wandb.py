"""wandb without the network: a fake ``wandb`` module records what seex asks of it (the id
rule, group, name, project), and a missing package is refused before anything is written."""

import sys
import types

import pytest

from seex.cli import main
from seex.run.hydra_app import compose
from seex.run.logger import Logger, wandb_id, wandb_settings

TOY = ["task=toy_reach", "distractors=none", "preset=debug", "logger.progress=false",
       "logger.tensorboard=false"]


@pytest.fixture
def fake_wandb(monkeypatch):
    """A ``wandb`` module whose ``init`` records its arguments and returns a run that records
    what is logged."""
    calls = []

    class FakeRun:
        def __init__(self, kwargs):
            self.kwargs, self.logged, self.finished = kwargs, [], False

        def log(self, metrics, step):
            self.logged.append((step, metrics))

        def finish(self):
            self.finished = True

    def init(**kwargs):
        calls.append(FakeRun(kwargs))
        return calls[-1]

    monkeypatch.setitem(sys.modules, "wandb", types.SimpleNamespace(init=init))
    return calls


def test_each_run_folder_is_one_wandb_run_across_resumes(tmp_path, fake_wandb):
    settings = {"project": "p", "entity": None, "group": "g", "name": "g/s0",
                "job_type": "pretrain"}
    first, other = tmp_path / "a" / "s0", tmp_path / "b" / "s0"  # the same last name
    for run_dir in (first, first, other):  # a start, its resume, another sweep's seed 0
        logger = Logger(run_dir, tensorboard=False, wandb=settings)
        logger.write(10, {"episode/return": 1.0})
        logger.close()
    ids = [run.kwargs["id"] for run in fake_wandb]
    assert ids[0] == ids[1] != ids[2]
    assert ids[0] == (first / "wandb_id.txt").read_text().strip() == wandb_id(first)
    assert all(run.kwargs["resume"] == "allow" and run.kwargs["project"] == "p"
               for run in fake_wandb)
    assert fake_wandb[0].logged == [(10, {"episode/return": 1.0})] and fake_wandb[0].finished


def test_group_and_name_come_from_the_run():
    cfg = compose("pretrain", ["agent=plan2explore", "ablation=no_exo_rec", "seed=3",
                               "task=toy_reach", "logger.wandb_project=grid"])
    settings = wandb_settings(cfg, "pretrain")
    assert settings == {"project": "grid", "entity": None,
                        "group": "pretrain/plan2explore/no_exo_rec/toy_reach",
                        "name": "pretrain/plan2explore/no_exo_rec/toy_reach/s3",
                        "job_type": "pretrain"}
    cfg.logger.wandb_group, cfg.logger.wandb_entity = "mine", "team"
    assert wandb_settings(cfg, "pretrain")["group"] == "mine"
    assert wandb_settings(cfg, "pretrain")["entity"] == "team"


def test_a_pretraining_and_its_finetuning_log_to_wandb(tmp_path, fake_wandb):
    run_dir = tmp_path / "pt"
    assert main(["pretrain", *TOY, "frames=300", "snapshots=[300]", f"run_dir={run_dir}",
                 "logger.wandb=true", "logger.wandb_project=grid"]) == 0
    assert main(["finetune", f"snapshot={run_dir}/snapshots/snapshot_300.pt", "task=toy_reach",
                 "frames=300", "logger.wandb=true", "logger.progress=false",
                 "logger.tensorboard=false"]) == 0
    pretrain, finetune = (run.kwargs for run in fake_wandb)
    assert pretrain["group"] == "pretrain/seex/none/toy_reach" and pretrain["project"] == "grid"
    assert finetune["group"] == "finetune/seex/none/toy_reach-f300/toy_reach"
    assert finetune["name"].endswith("/s0") and finetune["id"] != pretrain["id"]
    assert pretrain["config"]["run_dir"] == str(run_dir) and fake_wandb[0].logged


def test_a_missing_wandb_is_refused_before_anything_is_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "wandb", None)  # import wandb fails
    run_dir = tmp_path / "run"
    assert main(["pretrain", *TOY, f"run_dir={run_dir}", "logger.wandb=true"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("seex pretrain: error: logger.wandb=true needs the wandb package: pip "
                   "install 'seex[wandb]' (in a checkout: .venv/bin/pip install -e "
                   "'.[wandb]'), or leave logger.wandb=false")
    root = tmp_path / "sweep"
    assert main(["sweep", "run", "grid=debug_toy", f"root={root}",
                 "extra=[logger.wandb=true]"]) == 2
    assert "needs the wandb package" in capsys.readouterr().err
    assert not run_dir.exists() and not root.exists()
