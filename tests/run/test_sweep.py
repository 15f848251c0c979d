"""Sweeps through real Hydra launchers (joblib, submitit_local): PT → FT, skip, failures."""

import json

import pytest

from seex.cli import main
from seex.run.sweep import format_status, load_grid, status

# two seeds of one agent: 2 pre-training + 2 fine-tuning jobs (the seeds tell the runs apart)
GRID = ["grid=debug_toy", "seeds=[0,1]", "agents=[seex]"]


def _results(root):
    return sorted(root.glob("pretrain/*/*/s*/finetune/*/result.json"))


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["joblib", "submitit_local"])
def test_grid_runs_pretrain_then_finetune_and_reruns_skip(launcher, tmp_path, capsys):
    root = tmp_path / "sweep"
    assert main(["sweep", "run", *GRID, f"root={root}", f"launcher={launcher}"]) == 0
    results = _results(root)
    assert len(results) == 2, capsys.readouterr()
    seeds = {json.loads(p.read_text())["seed"] for p in results}
    assert seeds == {0, 1}  # each fine-tuning run inherits its pre-training seed
    rows = status(root)
    assert {state for _, state, _ in rows} == {"done"} and len(rows) == 4
    if launcher != "joblib":  # finished runs skip themselves whichever launcher starts them
        return
    stamps = [p.stat().st_mtime_ns for p in results]
    assert main(["sweep", "run", *GRID, f"root={root}", f"launcher={launcher}"]) == 0
    assert [p.stat().st_mtime_ns for p in _results(root)] == stamps  # finished runs skipped
    assert len(status(root)) == 4


@pytest.mark.slow
def test_a_failing_job_is_reported_and_does_not_stop_the_others(tmp_path):
    root = tmp_path / "sweep"
    # seed 1's pre-training run directory holds another run: that job alone is refused
    bad = root / "pretrain" / "seex" / "none" / "s1"
    bad.mkdir(parents=True)
    (bad / "config.yaml").write_text("frames: 1\n")  # another config: the run is refused
    main(["sweep", "run", *GRID, f"root={root}", "launcher=joblib"])
    rows = {run: (state, detail) for run, state, detail in status(root)}
    state, detail = rows[str(bad)]
    assert state == "failed" and "another config" in detail  # its last error line
    done = [run for run, (state, _) in rows.items() if state == "done"]
    assert len(done) == 2  # the other pre-training run and its fine-tuning run
    missing = [run for run, (state, _) in rows.items() if state == "missing"]
    assert missing == [str(bad / "finetune" / "toy_reach-f600-s1")]
    assert "missing" in format_status(status(root))


def test_grid_overrides_and_unknown_grid():
    grid = load_grid("debug_toy", ["seeds=[3]"])
    assert grid.seeds == [3] and grid.domain == "toy"
    with pytest.raises(Exception, match="valid grids"):
        load_grid("nope", [])


def test_status_of_a_missing_folder_is_an_error(tmp_path, capsys):
    assert main(["sweep", "status", str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err
