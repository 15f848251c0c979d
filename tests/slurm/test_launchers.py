"""The SLURM launchers without a scheduler (part of ``make test``): what ``seex sweep run``
hands Hydra, and the sbatch script and job pickle that Hydra and submitit write for
``launcher=slurm_gpu`` (an ``sbatch`` that refuses every job stands in for the scheduler;
``test_scheduler.py`` asks a real one)."""

import os
from pathlib import Path

import pytest
from slurmtools import gpu_submission

from seex.errors import SeexError
from seex.run.grid import load_grid
from seex.run.sweep import (
    SweepRunConfig,
    describe_launcher,
    launcher_settings,
    stage_commands,
)


def _settings(tmp_path, **options):
    cfg = SweepRunConfig(grid="debug_toy", **options)
    pretrain, _ = stage_commands(load_grid("debug_toy", []), cfg, tmp_path)
    return launcher_settings(pretrain)


def test_the_gpu_launcher_asks_for_a_gpu_a_time_limit_and_requeues(tmp_path):
    gpu = _settings(tmp_path, launcher="slurm_gpu")
    assert (gpu["gpus_per_node"], gpu["timeout_min"], gpu["max_num_timeout"]) == (1, 2880, 30)
    assert gpu["additional_parameters"] == {"requeue": True}
    assert describe_launcher(gpu) == ("each job asks for 2880 min, 1 GPU, 8 CPUs, 32 GB; "
                                      "submitit requeues it up to 30 times when it reaches its "
                                      "time limit")
    mine = _settings(tmp_path, launcher="slurm_gpu", partition="a100", timeout_min=600,
                     gpus_per_node=2, max_num_timeout=3)
    assert (mine["partition"], mine["timeout_min"], mine["gpus_per_node"],
            mine["max_num_timeout"]) == ("a100", 600, 2, 3)
    cpu = _settings(tmp_path, launcher="slurm_cpu")
    assert (cpu["gpus_per_node"], cpu["timeout_min"], cpu["max_num_timeout"]) == (None, 240, 10)
    assert describe_launcher(_settings(tmp_path, launcher="basic")) == ""


@pytest.mark.parametrize("options, words", [
    ({"launcher": "slurm"}, "is not one of basic"),
    ({"launcher": "basic", "partition": "gpu"}, "partition is an option of the SLURM launchers"),
    ({"launcher": "joblib", "timeout_min": 5}, "timeout_min is an option of the submitit"),
    ({"launcher": "slurm_gpu", "max_num_timeout": -2}, "max_num_timeout=-2 must be >= 0"),
])
def test_launcher_options_a_launcher_does_not_have_are_one_line_errors(tmp_path, options,
                                                                        words):
    with pytest.raises(SeexError, match=words):
        _settings(tmp_path, **options)


def test_an_unknown_launcher_field_names_the_fields(tmp_path):
    cfg = SweepRunConfig(grid="debug_toy", launcher="slurm_gpu")
    pretrain, _ = stage_commands(load_grid("debug_toy", []), cfg, tmp_path,
                                 ["hydra.launcher.acount=me"])
    with pytest.raises(SeexError, match="acount is not a field of launcher=slurm_gpu; its "
                                        "fields: account, "):
        launcher_settings(pretrain)


def test_the_gpu_jobs_submission_script(tmp_path):
    """Hydra and submitit write the sbatch script and the job pickle, then sbatch (here one
    that refuses) answers: the script asks for the GPU, the time limit, requeueing and the
    signal before the limit; the pickle holds the requeue count."""
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "sbatch").write_text("#!/bin/sh\necho 'sbatch: error: no scheduler in this test' >&2"
                                 "\nexit 1\n")
    (fake / "sbatch").chmod(0o755)
    env = {**os.environ, "PATH": f"{fake}{os.pathsep}{os.environ['PATH']}"}
    done, script, job = gpu_submission(tmp_path / "sweep", env=env)
    assert done.returncode == 2, done.stderr
    assert "no scheduler in this test" in done.stderr
    assert "2 of 2 runs of the grid are not done" in done.stderr.splitlines()[-1]
    lines = set(script.splitlines())
    assert {"#SBATCH --gpus-per-node=1", "#SBATCH --time=90", "#SBATCH --requeue",
            "#SBATCH --signal=USR2@300", "#SBATCH --partition=debug", "#SBATCH --cpus-per-task=8",
            "#SBATCH --mem=32GB"} <= lines, script
    assert (job._timeout_min, job._timeout_countdown) == (90, 30)
    assert not Path(tmp_path / "sweep" / "pretrain").exists()  # no run started
