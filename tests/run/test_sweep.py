"""Sweeps through real Hydra launchers (joblib, submitit_local): PT → FT, skip, failures."""

import json
import re
import signal
import subprocess
import sys
import time

import pytest

from seex.cli import main
from seex.run.logger import read_metrics
from seex.run.sweep import format_status, load_grid, status

# One agent on toy_reach at the debug preset, 300 pre-training frames: the seeds tell the runs
# apart. Every job is a process that imports torch, so the jobs are few.
GRID = ["grid=debug_toy", "agents=[seex]", "pretrain_frames=300", "snapshots=[300]",
        "finetune_from=[300]"]


def _results(root):
    return sorted(root.glob("pretrain/*/*/s*/finetune/*/result.json"))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """Two seeds through the joblib launcher; seed 2's pre-training run directory holds
    another run, so that job alone is refused."""
    root = tmp_path_factory.mktemp("sweep") / "sweep"
    bad = root / "pretrain" / "seex" / "none" / "s2"
    bad.mkdir(parents=True)
    (bad / "config.yaml").write_text("frames: 1\n")  # another config: the run is refused
    # a run is not done: the command says so (a study must not analyse it)
    assert main(["sweep", "run", *GRID, "seeds=[1,2]", f"root={root}", "launcher=joblib"]) == 2
    return root, bad


@pytest.mark.slow
def test_grid_runs_pretrain_then_finetune(sweep):
    root, _ = sweep
    results = _results(root)
    assert len(results) == 1
    seeds = {json.loads(p.read_text())["seed"] for p in results}
    assert seeds == {1}  # each fine-tuning run inherits its pre-training seed (not 0)


@pytest.mark.slow
def test_a_failing_job_is_reported_and_does_not_stop_the_others(sweep):
    root, bad = sweep
    rows = {run: (state, detail) for run, state, detail in status(root)}
    state, detail = rows[str(bad)]
    assert state == "failed" and "another config" in detail  # its last error line
    done = [run for run, (state, _) in rows.items() if state == "done"]
    assert len(done) == 2  # the other pre-training run and its fine-tuning run
    missing = [run for run, (state, _) in rows.items() if state == "missing"]
    assert missing == [str(bad / "finetune" / "toy_reach-f300-s2")]
    assert "missing" in format_status(status(root))


@pytest.mark.slow
def test_rerunning_the_grid_skips_finished_runs(sweep):
    root, bad = sweep
    stamps = [p.stat().st_mtime_ns for p in _results(root)]
    before = status(root)
    # the runs skip themselves, whichever launcher starts them: the basic one, in its process
    main(["sweep", "run", *GRID, "seeds=[1,2]", f"root={root}", "launcher=basic"])
    assert [p.stat().st_mtime_ns for p in _results(root)] == stamps  # finished runs skipped
    assert status(root) == before  # and the refused one is refused again


@pytest.mark.slow
def test_submitit_local_launcher_runs_pretrain_then_finetune(tmp_path, capsys):
    root = tmp_path / "sweep"
    assert main(["sweep", "run", *GRID, "seeds=[3]", f"root={root}",
                 "launcher=submitit_local"]) == 0
    (result,) = _results(root)
    assert json.loads(result.read_text())["seed"] == 3, capsys.readouterr()
    rows = status(root)
    assert {state for _, state, _ in rows} == {"done"} and len(rows) == 2


def test_grid_overrides_and_unknown_grid():
    grid = load_grid("debug_toy", ["seeds=[3]"])
    assert grid.seeds == [3] and grid.domain == "toy"
    with pytest.raises(Exception, match="valid grids"):
        load_grid("nope", [])


def test_a_grid_pretrains_its_pretrain_task_and_fine_tunes_it_on_the_toy_domain(tmp_path):
    from seex.errors import SeexError
    from seex.run.grid import grid_tasks
    from seex.run.sweep import SweepRunConfig, stage_commands

    grid = load_grid("debug_toy", ["pretrain_task=toy_explore"])
    pretrain, _ = stage_commands(grid, SweepRunConfig(), tmp_path)
    assert "task=toy_explore" in pretrain and "task=toy_reach" not in pretrain
    assert grid_tasks(grid) == ["toy_explore"]
    assert "task=toy_reach" in stage_commands(load_grid("debug_toy", []), SweepRunConfig(),
                                              tmp_path)[0]
    with pytest.raises(SeexError, match="pretrain_task='walker_walk' is not a task of domain "
                                        "toy; give one of toy_reach, toy_explore"):
        load_grid("debug_toy", ["pretrain_task=walker_walk"])


def test_status_of_a_missing_folder_is_an_error(tmp_path, capsys):
    assert main(["sweep", "status", str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err


@pytest.mark.slow
def test_sigterm_to_the_sweep_stops_its_stage_and_a_rerun_resumes(tmp_path):
    """SIGTERM to ``seex sweep run`` itself: it hands the signal to the stage in progress (the
    pre-training, inside the basic launcher), which checkpoints and stops; the sweep exits 143
    with one line, and the same command resumes the run, every metrics frame once."""
    root = tmp_path / "sweep"
    args = [sys.executable, "-m", "seex.cli", "sweep", "run", *GRID[:2], "pretrain_frames=800",
            "snapshots=[800]", "finetune_from=[800]", "finetune_frames=200",
            "extra=[logger.progress=false,logger.tensorboard=false]", f"root={root}"]
    run = root / "pretrain" / "seex" / "none" / "s0"
    sweep = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while _last_frame(run) < 300:  # updates start at frame 200
        assert time.time() < deadline and sweep.poll() is None, "no updates"
        time.sleep(0.2)
    sweep.send_signal(signal.SIGTERM)
    err = sweep.communicate(timeout=120)[1]
    assert sweep.returncode == 128 + signal.SIGTERM, err
    lines = err.strip().splitlines()
    assert lines[-1] == ("seex sweep: stopped by SIGTERM: the pretrain stage stopped (exit "
                         "status 143); rerun the same command to resume")
    frame = int(re.search(r"stopped by SIGTERM at frame (\d+)", err).group(1))
    assert status(root)[0][:2] == (str(run), "stopped")
    again = subprocess.run(args, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert status(root)[0] == (str(run), "done", f"resumed 1× (at frame {frame})")
    frames = [m["frame"] for m in read_metrics(run) if "perf/fps" in m]
    assert frames == list(range(100, 801, 100))  # none lost, none twice


def _last_frame(run_dir):
    path = run_dir / "metrics.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    return max((json.loads(x)["frame"] for x in lines if x.endswith("}")), default=0)
