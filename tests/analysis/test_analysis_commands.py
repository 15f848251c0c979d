"""``seex analyze uncertainty | ood | coverage`` end to end on a tiny real pre-training run
(debug preset, toy_reach), their bad inputs, and their JSON files in ``seex report``."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from seex.cli import main
from seex.envs import EXPERT_SCORES


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny models run fastest on one thread (and do not fight other processes for cores)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _pretrain(run_dir: Path, agent: str) -> Path:
    assert main(["pretrain", f"agent={agent}", "task=toy_reach", "distractors=driving",
                 "preset=debug", "frames=300", "train.seed_frames=250", "snapshots=[]",
                 "logger.progress=false", "logger.tensorboard=false", f"run_dir={run_dir}"]) == 0
    return run_dir


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory) -> Path:
    return _pretrain(tmp_path_factory.mktemp("analyses") / "runs" / "pt", "seex")


@pytest.fixture(scope="module")
def plan2explore(pretrained) -> Path:
    return _pretrain(pretrained.parent / "p2e", "plan2explore")


def _snapshot(run_dir: Path) -> str:
    return str(run_dir / "snapshots" / "snapshot_300.pt")


def _analysis(pretrained: Path, name: str) -> Path:
    return pretrained.parent / "analysis" / f"{name}.json"


@pytest.fixture(scope="module")
def uncertainty(pretrained, plan2explore) -> tuple[Path, str]:
    """Table 1's second block: SeeX's exploration policy collects the states for both; the
    file and what the command printed."""
    out = _analysis(pretrained, "uncertainty")
    snapshots = f"snapshots=[{_snapshot(pretrained)},{_snapshot(plan2explore)}]"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["analyze", "uncertainty", snapshots, f"policy={_snapshot(pretrained)}",
                     "states=30", "fit_states=30", "fit_updates=5", f"out={out}"]) == 0
    return out, printed.getvalue()


@pytest.fixture(scope="module")
def ood(pretrained) -> Path:
    out = _analysis(pretrained, "ood")
    assert main(["analyze", "ood", f"snapshot={_snapshot(pretrained)}", "test=random",
                 "episodes=1", f"out={out}"]) == 0
    return out


@pytest.fixture(scope="module")
def coverage(pretrained) -> Path:
    out = _analysis(pretrained, "coverage")
    assert main(["analyze", "coverage", f"run_dir={pretrained}", "episodes=0",
                 "skip_seed=false", "k=5", f"out={out}"]) == 0
    return out


def test_uncertainty_command(pretrained, uncertainty):
    out, printed = uncertainty
    result = json.loads(out.read_text())
    assert json.loads(printed) == result and result["analysis"] == "uncertainty"
    assert result["policy"] == _snapshot(pretrained) and "exo_measure" in result
    seex, p2e = result["results"]
    assert (seex["agent"], p2e["agent"]) == ("seex", "plan2explore")
    assert seex["policy_agent"] == p2e["policy_agent"] == "seex"
    assert seex["domain"] == "toy" and seex["states"] == p2e["states"] == 30
    assert seex["pretrain_frame"] == 300 and seex["headline"] == ["U(s+)", "U(s-)"]
    assert {"U(s+)", "U(s-)", "U(s+) refit", "KL(s+)", "KL(s-)"} == set(seex["measures"])
    assert p2e["headline"] == ["U(z)"] and {"U(z)", "U(z) refit", "KL(z)"} == set(p2e["measures"])
    for entry in (seex, p2e):
        for measure in entry["measures"].values():
            assert np.isfinite([measure["mean"], measure["std"]]).all()


def test_ood_command(ood):
    result = json.loads(ood.read_text())
    assert result["analysis"] == "ood" and result["task"] == "toy_reach"
    train, test = result["train"], result["test"]
    assert (train["distractors"], test["distractors"]) == ("driving", "random")
    for side in (train, test):
        assert len(side["returns"]) == 1
        assert side["normalized_score"] == pytest.approx(
            side["returns"][0] / EXPERT_SCORES["toy_reach"])
    expected = (test["normalized_score"] - train["normalized_score"]) / train["normalized_score"]
    assert result["drop"] == pytest.approx(expected)
    assert result["difference"] == pytest.approx(
        test["normalized_score"] - train["normalized_score"])


def test_coverage_command(pretrained, coverage):
    result = json.loads(coverage.read_text())
    episodes = sorted((pretrained / "replay").glob("*.npz"))
    assert result["verified"] is True and result["episodes_replayed"] == len(episodes)
    assert [c["mean_abs_diff"] for c in result["replay_check"]] == [0.0] * len(episodes)
    steps = sum(int(p.stem.split("-")[1]) for p in episodes)
    assert result["run"]["states"] == result["baseline"]["states"] == steps
    assert result["dims"] == 4 and result["dims_used"] == [0, 1]  # the goal never moves
    assert result["grid"]["dims"] == ["x", "y"] and result["grid"]["cells"] == 20
    for side in ("run", "baseline"):
        assert 0 < result[side]["histogram_entropy"] <= result["histogram_entropy_max"]
        assert np.isfinite(result[side]["knn_entropy"])
        assert 1 / 400 <= result[side]["grid_coverage"] <= min(1.0, steps / 400)


def test_coverage_replays_toy_explore_with_its_walls_beside_a_control(tmp_path):
    """Two random-action toy_explore runs with reflecting walls (no update): the config records
    the walls, the replay uses them (verified: a disc that starts by a wall bounces off it),
    and ``control=`` measures the second run beside the first."""
    runs = []
    for seed in (0, 1):
        run_dir = tmp_path / f"r{seed}"
        assert main(["pretrain", "agent=plan2explore", "task=toy_explore", "distractors=none",
                     "boundary=reflect", "preset=debug", "frames=200", "train.seed_frames=200",
                     f"seed={seed}", "snapshots=[]", "logger.progress=false",
                     "logger.tensorboard=false", f"run_dir={run_dir}"]) == 0
        runs.append(run_dir)
    out = tmp_path / "coverage.json"
    assert main(["analyze", "coverage", f"run_dir={runs[0]}", f"control={runs[1]}",
                 "episodes=0", "skip_seed=false", "k=5", f"out={out}"]) == 0
    result = json.loads(out.read_text())
    assert result["boundary"] == "reflect" and result["verified"] is True
    assert len(result["replay_check"]) == 4  # two episodes of each run
    for side in ("run", "control", "baseline"):
        found = result[side]
        assert 0 <= found["grid_entropy"] <= result["grid"]["entropy_max"]
        assert 0 <= found["wall_share"] <= 1 and found["far_quarter"] in (0.0, 0.5, 1.0)
        assert 0 <= found["saturated"] < 0.05  # uniform actions: 1 % beyond 0.99
    compared = result["against_control"]
    assert compared["saturated"]["difference"] == pytest.approx(
        result["run"]["saturated"] - result["control"]["saturated"])
    assert set(compared) == {"grid_coverage", "grid_entropy", "wall_share", "far_quarter",
                             "saturated", "action_mean_abs", "knn_entropy"}
    assert main(["analyze", "coverage", f"run_dir={runs[0]}", "control=/no/such/run"]) == 2


@pytest.mark.parametrize("argv, named", [
    (["analyze", "uncertainty", "snapshots=[]"], "snapshots"),
    (["analyze", "uncertainty", "snapshots=[missing.pt]"], "does not exist"),
    (["analyze", "uncertainty", "snapshots=[a.pt]", "states=0"], "states=0"),
    (["analyze", "ood", "snapshot=missing.pt", "episodes=0"], "episodes=0"),
    (["analyze", "coverage", "run_dir=/nonexistent/run"], "config.yaml"),
    (["analyze", "coverage", "run_dir=x", "colour=red"], "colour"),
    (["analyze", "nothing"], "unknown analysis"),
])
def test_bad_input_is_one_line(argv, named, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err, err


def test_policy_must_be_known(pretrained, capsys):
    assert main(["analyze", "uncertainty", f"snapshots=[{_snapshot(pretrained)}]",
                 "policy=smart", "states=5"]) == 2
    assert "policy='smart'" in capsys.readouterr().err


def test_analysis_files_appear_in_the_report(pretrained, uncertainty, ood, coverage,
                                             report_page, capsys):
    """The three analyses' JSON files plus one fine-tuning result."""
    root = pretrained.parent
    ft = root / "ft"
    ft.mkdir()
    (ft / "config.yaml").write_text("seed: 0\nsnapshot: x.pt\n")
    (ft / "eval.jsonl").write_text(json.dumps({"frame": 300, "normalized_score": 0.5}) + "\n")
    (ft / "result.json").write_text(json.dumps({"agent": "seex", "task": "toy_reach", "seed": 0,
                                                "normalized_score": 0.5}))
    out = root / "report"
    assert main(["report", f"runs={root}/**/result.json", f"out={out}"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"]["analyses"] == 3
    ood = json.loads((root / "analysis" / "ood.json").read_text())
    (row,) = summary["analyses"]["ood_table"]
    assert row["drop"] == pytest.approx(ood["drop"])
    page = report_page(out)  # valid, images open, every table names its statistic
    assert len(page.tables) >= 3
    html = (out / "index.html").read_text()
    for heading in ("Uncertainty (Table 1)", "OOD distractors (Fig. 6b)", "State-space coverage"):
        assert heading in html
    uncertainty = json.loads((root / "analysis" / "uncertainty.json").read_text())
    mean = uncertainty["results"][0]["measures"]["U(s-)"]["mean"]
    assert f"{mean:.3f}"[:4] in html or f"{mean:.3g}" in html
    assert "wrote" in capsys.readouterr().out
