"""Methods from outside the package: ``examples/custom_intrinsic`` (latent RND) run through
``seex pretrain`` → ``seex finetune`` by its import string, found through an entry point, and
the errors for plug-ins that cannot be found."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from seex.errors import SeexError
from seex.intrinsic import registry
from seex.run.logger import read_metrics

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "custom_intrinsic"
PLUGIN = "latent_rnd:LatentRND"
QUIET = ["logger.progress=false", "logger.tensorboard=false"]


def _python(*args: str, cwd: Path, path: list[Path]) -> subprocess.CompletedProcess:
    """Run python in ``cwd`` with ``path`` (and the seex checkout) on PYTHONPATH."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(map(str, [*path, ROOT]))}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


def test_a_plugin_pretrains_and_finetunes_from_outside_the_package(tmp_path):
    pretrain, finetune = tmp_path / "pt", tmp_path / "ft"
    done = _python("-m", "seex.cli", "pretrain", f"agent.name={PLUGIN}", "task=toy_reach",
                   "distractors=none", "preset=debug", "frames=400", "snapshots=[]",
                   f"run_dir={pretrain}", *QUIET, cwd=tmp_path, path=[EXAMPLE])
    assert done.returncode == 0, done.stderr
    keys = set().union(*read_metrics(pretrain))
    assert {"pretrain/intrinsic/loss", "pretrain/behavior/reward", "pretrain/wm/exo/kl"} <= keys
    assert json.loads((pretrain / "done.json").read_text())["agent"] == PLUGIN
    snapshot = pretrain / "snapshots" / "snapshot_400.pt"
    done = _python("-m", "seex.cli", "finetune", f"snapshot={snapshot}", "task=toy_reach",
                   "frames=300", "train.eval_every=300", "train.eval_episodes=1",
                   f"run_dir={finetune}", *QUIET, cwd=tmp_path, path=[EXAMPLE])
    assert done.returncode == 0, done.stderr
    result = json.loads((finetune / "result.json").read_text())
    assert result["agent"] == PLUGIN and result["finetune_frames"] == 300


ENTRY_POINT = """
import json, sys
from seex.intrinsic import registry
from seex.run.logger import read_metrics
names = registry.method_names()
light = "torch" not in sys.modules
cls = registry.plugin_class("latent_rnd")
print(json.dumps({"names": list(names), "light": light, "class": cls.__qualname__,
                  "separated": registry.separated("latent_rnd")}))
"""


def test_an_installed_entry_point_names_a_method(tmp_path):
    info = tmp_path / "seex_latent_rnd-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: seex-latent-rnd\n"
                                   "Version: 0.1.0\n")
    (info / "entry_points.txt").write_text(f"[{registry.GROUP}]\nlatent_rnd = {PLUGIN}\n")
    done = _python("-c", ENTRY_POINT, cwd=tmp_path, path=[tmp_path, EXAMPLE])
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.splitlines()[-1])
    assert "latent_rnd" in found["names"] and found["light"]
    assert found["class"] == "LatentRND" and found["separated"] is True


def test_plugins_that_cannot_be_found_are_one_clear_error():
    with pytest.raises(SeexError, match="no module 'no_such_package.rewards'"):
        registry.check_method("no_such_package.rewards:Reward")
    with pytest.raises(SeexError, match="not an import string"):
        registry.check_method("seex.intrinsic.icm:")
    with pytest.raises(SeexError, match="cannot be imported.*NoSuchReward"):
        registry.plugin_class("seex.intrinsic.icm:NoSuchReward")
    with pytest.raises(SeexError, match="unknown agent 'nosuch'.*import string"):
        registry.check_method("nosuch")


def test_the_example_keeps_the_contract_of_the_built_in_methods(monkeypatch):
    from tests import test_baselines as contract

    monkeypatch.syspath_prepend(str(EXAMPLE))
    contract.test_contract_shape_finite_no_world_model_gradient_round_trip(PLUGIN)
    contract.test_full_agent_update_keeps_the_world_model_out_of_intrinsic_training(PLUGIN)
