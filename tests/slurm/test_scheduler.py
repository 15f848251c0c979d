"""The cluster path against a real SLURM scheduler (``make slurm-local && make test-slurm``):
the tests' grid through ``launcher=submitit_slurm``, a pre-training job that the scheduler
requeues while it trains, SIGTERM to the sweep's own process, and the GPU launcher's script
answered by the scheduler. At the debug preset; minutes in all."""

import json
import re
import signal
import subprocess

import pytest
from slurmtools import REPO, gpu_submission, last_frame, sweep_args, wait_until

from seex.run.grid import status
from seex.run.logger import read_metrics

pytestmark = pytest.mark.slurm

#: A pre-training long enough to be interrupted while it updates (updates start at frame 200;
#: the periodic checkpoints at 1000 and 2000 frames are not the interruption's).
LONG = ["pretrain_frames=2000", "snapshots=[2000]", "finetune_from=[2000]",
        "extra=[logger.progress=false,logger.tensorboard=false,train.checkpoint_every=1000]"]


def _squeue(*args: str) -> list[str]:
    out = subprocess.run(["squeue", "-h", *args], capture_output=True, text=True, check=True)
    return out.stdout.split()


def _job(root) -> str:
    """The SLURM id of the sweep's one running job (its submitit folder's name: ``<id>``, or
    ``<id>_<task>`` in a job array)."""
    def folders():
        found = (root / ".submitit").glob("[0-9]*")
        return [d.name for d in found if d.is_dir()] if (root / ".submitit").is_dir() else []

    wait_until(lambda: folders() and _squeue("-j", folders()[0], "-o", "%T") == ["RUNNING"],
               "the job to run")
    (job,) = folders()
    return job


def _log(root, job: str) -> str:
    """The job's stderr (every attempt: submitit opens it in append mode)."""
    return "".join(p.read_text() for p in (root / ".submitit" / job).glob("*_log.err"))


def _every_frame_once(run) -> list[int]:
    """The frames the run was resumed at, after checking that its metrics hold every logged
    frame once and its replay every episode once."""
    frames = [m["frame"] for m in read_metrics(run) if "perf/fps" in m]
    assert frames == list(range(100, 2001, 100))  # none lost, none twice
    done = json.loads((run / "done.json").read_text())
    assert done["frames"] == 2000
    indices = sorted(int(p.name.split("-")[0]) for p in (run / "replay").glob("*.npz"))
    assert indices == list(range(done["episodes"]))  # each episode once
    return [m["frame"] for m in read_metrics(run) if "machine" in m][1:]


def test_the_tests_grid_runs_to_its_finetuning_results(tmp_path):
    root = tmp_path / "sweep"
    done = subprocess.run(sweep_args(root, "agents=[seex,plan2explore]",
                                     "launcher=submitit_slurm"),
                          capture_output=True, text=True, cwd=REPO, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "each job asks for 60 min, no GPU, 1 CPU" in done.stdout
    results = sorted(root.glob("pretrain/*/none/s0/finetune/toy_reach-f600-s0/result.json"))
    assert [p.parts[-6] for p in results] == ["plan2explore", "seex"]
    assert {state for _, state, _ in status(root)} == {"done"} and len(status(root)) == 4
    assert list((root / ".submitit").glob("*_*/*_log.out"))  # the jobs ran under SLURM


def test_a_requeued_pretraining_resumes_and_keeps_every_frame_once(tmp_path):
    """``scontrol requeue`` while the job updates: SLURM sends SIGTERM, seex checkpoints and
    the job exits without a result; SLURM starts it again, it resumes from the run folder and
    finishes, and the sweep goes on to fine-tuning."""
    root = tmp_path / "sweep"
    sweep = subprocess.Popen(sweep_args(root, "launcher=submitit_slurm", *LONG), cwd=REPO,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = root / "pretrain" / "seex" / "none" / "s0"
    job = _job(root)
    wait_until(lambda: last_frame(run) >= 300, "updates")
    subprocess.run(["scontrol", "requeue", job], check=True)
    # SLURM holds a requeued job back (BeginTime, about 2 minutes): let it start now
    wait_until(lambda: _squeue("-j", job, "-o", "%T") == ["PENDING"], "the requeue")
    subprocess.run(["scontrol", "update", f"jobid={job}", "StartTime=now"], check=True)
    out = sweep.communicate(timeout=900)[0]
    assert sweep.returncode == 0, out
    stopped = re.search(r"stopped by SIGTERM at frame (\d+); rerun", _log(root, job))
    assert stopped, _log(root, job)
    frame = int(stopped.group(1))
    assert 300 <= frame < 2000
    assert _every_frame_once(run) == [frame]  # resumed once, at the checkpoint of the signal
    restarts = subprocess.run(["scontrol", "show", "job", job], capture_output=True, text=True)
    assert "Restarts=1" in restarts.stdout or restarts.returncode != 0  # gone after MinJobAge
    rows = {r: (state, detail) for r, state, detail in status(root)}
    assert rows[str(run)] == ("done", f"resumed 1× (at frame {frame})")
    assert f"done     {run}  — resumed 1× (at frame {frame})" in out  # the sweep's status
    (result,) = root.glob("pretrain/seex/none/s0/finetune/*/result.json")


def test_sigterm_to_the_sweep_stops_its_jobs_and_a_rerun_resumes(tmp_path):
    root = tmp_path / "sweep"
    args = sweep_args(root, "launcher=submitit_slurm", *LONG)
    sweep = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    run = root / "pretrain" / "seex" / "none" / "s0"
    job = _job(root)
    wait_until(lambda: last_frame(run) >= 300, "updates")
    sweep.send_signal(signal.SIGTERM)
    err = sweep.communicate(timeout=120)[1]
    assert sweep.returncode == 128 + signal.SIGTERM, err
    assert err.strip().splitlines()[-1] == (
        "seex sweep: stopped by SIGTERM: the pretrain stage stopped (ended by SIGTERM); rerun "
        "the same command to resume")
    assert f"cancelled SLURM jobs {job.split('_')[0]}" in err
    wait_until(lambda: not _squeue("-j", job.split("_")[0]), "the job to end", timeout=90)
    stopped = re.search(r"stopped by SIGTERM at frame (\d+); rerun", _log(root, job))
    assert stopped, _log(root, job)
    assert status(root)[0][:2] == (str(run), "stopped")
    again = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stdout + again.stderr
    assert _every_frame_once(run) == [int(stopped.group(1))]


def test_the_scheduler_answers_the_gpu_launchers_script(tmp_path):
    """This node has no GPU: the scheduler refuses the GPU launcher's script for its GPU
    request, and accepts the same script without it (``sbatch --test-only``: its time limit,
    requeue and signal are valid; CPUs and memory set to what this node has)."""
    done, script, job = gpu_submission(tmp_path / "sweep", "hydra.launcher.cpus_per_task=1",
                                       "hydra.launcher.mem_gb=1")
    assert done.returncode == 2
    assert "Invalid generic resource (gres) specification" in done.stderr
    assert {"#SBATCH --gpus-per-node=1", "#SBATCH --time=90", "#SBATCH --requeue",
            "#SBATCH --cpus-per-task=1", "#SBATCH --mem=1GB"} <= set(script.splitlines())
    assert job._timeout_countdown == 30
    cpu = tmp_path / "cpu.sh"
    cpu.write_text(script.replace("#SBATCH --gpus-per-node=1\n", ""))
    test = subprocess.run(["sbatch", "--test-only", str(cpu)], capture_output=True, text=True)
    assert test.returncode == 0 and "to start at" in test.stderr, test.stderr
