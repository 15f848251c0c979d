"""bench/explore.py at a tiny size: one real pre-training per variant, its behaviour, coverage
and disagreement probe in the JSON, and the exploration criteria."""

import json
from pathlib import Path

from tests.benchtools import bench_module, finite, run_bench

TINY = ("preset=debug,frames=400,train.seed_frames=200,train.train_every=20,"
        "train.log_every=100,distractors=none")


def test_explore_runs_a_variant_and_reports_behaviour_coverage_and_disagreement(tmp_path):
    data = run_bench("explore.py", tmp_path / "explore.json", "--agents", "plan2explore",
                     "--seeds", "0", "--no-default",
                     "--variant", f"zc:{TINY},agent.behavior.critic_init=zero",
                     "--root", str(tmp_path / "runs"), "--workers", "1")
    rows = {row["variant"]: row for row in data["runs"]}
    assert set(rows) == {"zc"}
    for row in rows.values():
        assert 0.0 <= row["saturated"] <= 1.0 and 0.0 < row["mean_abs"] <= 1.0
        assert 0.0 < row["grid"] <= 1.0 and 0.0 < row["grid_random"] <= 1.0
        assert finite(row["knn"]) and finite(row["knn_random"]) and row["verified"]
        assert set(row["disagreement"]) == {"c=0.0", "c=0.5", "c=1.0", "uniform", "actor"}
        assert all(value > 0 for value in row["disagreement"].values())
        assert [frame for frame, _ in row["curves"]["pretrain/action/saturated"]] == [300, 400]
    assert rows["zc"]["overrides"][-1] == "agent.behavior.critic_init=zero"
    for row in rows.values():  # the variant's value replaces the study's (frames=4000 there)
        assert json.loads((Path(row["run_dir"]) / "done.json").read_text())["frames"] == 400


def test_the_exploration_criteria():
    explore = bench_module("explore")
    row = {"saturated": 0.25, "grid": 0.30, "grid_random": 0.30}
    assert explore.passes(row)
    assert not explore.passes({**row, "saturated": 0.26})
    assert not explore.passes({**row, "grid": 0.29})
