"""bench/explore.py and bench/curves.py at a tiny size: one real pre-training per variant and
its null control, their behaviour, coverage and disagreement probe in the JSON, the sanity
stage's criterion; the curve's mask and coverage at each snapshot."""

import json
from pathlib import Path

from tests.benchtools import bench_module, finite, run_bench

TINY = ("preset=debug,frames=400,train.seed_frames=200,train.train_every=20,"
        "train.log_every=100,distractors=none")


def test_explore_runs_a_variant_and_reports_behaviour_coverage_and_disagreement(tmp_path):
    data = run_bench("explore.py", tmp_path / "explore.json", "--agents", "plan2explore",
                     "--seeds", "0", "--no-default", "--task", "toy_explore", "--control",
                     "--variant", f"zc:{TINY},agent.behavior.critic_init=zero,boundary=reflect",
                     "--root", str(tmp_path / "runs"), "--workers", "1")
    rows = {row["variant"]: row for row in data["runs"]}
    assert set(rows) == {"zc", "zc-null"}
    assert rows["zc-null"]["overrides"][-1] == "agent.intrinsic.scale=0"
    assert rows["zc"]["control_dir"] == rows["zc-null"]["run_dir"]
    assert rows["zc-null"]["control_dir"] is None and "grid_control" not in rows["zc-null"]
    assert 0.0 < rows["zc"]["grid_control"] <= 1.0
    assert "task=toy_explore" in data["study"]
    for row in rows.values():
        config = (Path(row["run_dir"]) / "config.yaml").read_text()
        assert "task: toy_explore" in config and "boundary: reflect" in config
        assert 0.0 <= row["far_quarter"] <= 1.0 and 0.0 <= row["wall_share"] <= 1.0
        assert 0.0 <= row["grid_entropy"] <= 6.0 and 0.0 <= row["grid_entropy_random"] <= 6.0
        assert 0.0 <= row["saturated"] <= 1.0 and 0.0 < row["mean_abs"] <= 1.0
        assert 0.0 < row["grid"] <= 1.0 and 0.0 < row["grid_random"] <= 1.0
        assert finite(row["knn"]) and finite(row["knn_random"]) and row["verified"]
        assert set(row["disagreement"]) == {"c=0.0", "c=0.5", "c=1.0", "uniform", "actor"}
        assert all(value > 0 for value in row["disagreement"].values())
        assert [frame for frame, _ in row["curves"]["pretrain/action/saturated"]] == [300, 400]
    assert rows["zc"]["overrides"][-1] == "boundary=reflect"
    for row in rows.values():  # the variant's value replaces the study's (frames=4000 there)
        assert json.loads((Path(row["run_dir"]) / "done.json").read_text())["frames"] == 400


def test_the_sanity_criterion_needs_0_15_over_random_and_the_null_control():
    explore = bench_module("explore")
    row = {"grid": 0.50, "grid_random": 0.35, "grid_control": 0.35}
    assert explore.passes(row)
    assert not explore.passes({**row, "grid_random": 0.36})
    assert not explore.passes({**row, "grid_control": 0.36})
    assert explore.passes({"grid": 0.50, "grid_random": 0.35})  # no control: random alone
    table = explore.coverage_markdown([
        {**row, "label": "plan2explore", "variant": "default", "seed": 0, "seconds": 600,
         "far_quarter": 0.5, "far_quarter_control": 0.1, "far_quarter_random": 0.0,
         "saturated": 0.4, "saturated_control": 0.3},
        {"grid": 0.35, "grid_random": 0.3, "label": "plan2explore", "variant": "default-null",
         "seed": 0, "seconds": 540, "saturated": 0.3}]).splitlines()
    assert table[2] == ("| plan2explore default | 0 | 0.500 | 0.350 | 0.350 | +0.150 | +0.150 | "
                        "0.50 / 0.10 / 0.00 | — / — / — | — / — / — | 0.40 / 0.30 | 10.0 | yes |")
    assert table[3].endswith("| — | 0.300 | — | +0.050 | — / — / — | — / — / — | — / — / — "
                             "| 0.30 | 9.0 | control |")


def test_the_branch_table_marks_a_collapsed_endo_branch():
    explore = bench_module("explore")
    rows = [{"label": "seex", "variant": "default", "seed": 0,
             "final": {"wm/endo/kl_value": 0.19, "wm/exo/kl_value": 11.6, "wm/mask_mean": 0.77}},
            {"label": "seex", "variant": "default", "seed": 1,
             "final": {"wm/endo/kl_value": 5.47, "wm/exo/kl_value": 7.53, "wm/mask_mean": 0.11}},
            {"label": "plan2explore", "variant": "default", "seed": 0,
             "final": {"actor/std": 0.5}}]  # one branch: no line
    lines = explore.branch_markdown(rows).splitlines()
    assert lines[2:] == ["| seex default | 0 | 0.19 | 11.60 | 0.770 | yes |",
                         "| seex default | 1 | 5.47 | 7.53 | 0.110 | no |"]


def test_the_study_table_joins_each_coverage_analysis_with_its_runs_branches(tmp_path):
    explore = bench_module("explore")
    for agent, seed, lines in (
            ("seex", 3, [{"frame": 10, "pretrain/wm/endo/kl_value": 4.0},
                         {"frame": 20, "pretrain/wm/endo/kl_value": 0.66,
                          "pretrain/wm/exo/kl_value": 6.63, "pretrain/wm/mask_mean": 0.765},
                         {"frame": 30, "pretrain/actor/std": 0.4}]),  # later line, no branch
            ("plan2explore", 0, [{"frame": 20, "pretrain/wm/endo/kl_value": 6.09}])):
        run = tmp_path / "part" / "pretrain" / agent / "none" / f"s{seed}"
        run.mkdir(parents=True)
        (run / "metrics.jsonl").write_text("\n".join(json.dumps(line) for line in lines))
        analysis = tmp_path / "part" / "analysis"
        analysis.mkdir(exist_ok=True)
        (analysis / f"coverage_{agent}_s{seed}.json").write_text(json.dumps({
            "agent": agent, "run_dir": str(run), "run": {"grid_coverage": 0.17,
                                                         "wall_share": 0.887},
            "baseline": {"grid_coverage": 0.253}}))
    table = explore.study_markdown(explore.study_rows(tmp_path)).splitlines()
    assert table[2:] == [
        "| part | plan2explore | 0 | 0.170 | 0.253 | 0.887 | 6.09 | n/a | n/a | no |",
        "| part | seex | 3 | 0.170 | 0.253 | 0.887 | 0.66 | 6.63 | 0.765 | yes |"]


def test_curves_score_the_mask_and_the_coverage_at_each_snapshot(tmp_path):
    data = run_bench("curves.py", tmp_path / "curve.json", "--updates", "20", "--points", "2",
                     "--episodes", "1", "--root", str(tmp_path / "runs"), "--override",
                     "preset=debug", "train.seed_frames=200", "train.train_every=20",
                     "distractors=none")
    job, rows = data["job"], data["rows"]
    assert job["updates"] == [10, 20] and job["snapshots"] == [400, 600]
    assert [row["updates"] for row in rows] == [10, 20]
    for row in rows:
        assert 0.0 <= row["mask_iou"] <= 1.0 and 0.0 < row["agent_area"] < 1.0
        assert row["updates_per_second"] > 0
        if row["episodes"]:  # a window in which an episode ended: its coverage
            assert 0.0 < row["grid"] <= 1.0 and 0.0 < row["grid_random"] <= 1.0
    assert sum(row["episodes"] for row in rows) >= 1
    curves = bench_module("curves")
    table = curves.markdown(data)
    assert table.count("\n") == 3 and f"| 20 | {rows[1]['updates_per_second']:.2f} |" in table


def test_explore_jobs_run_the_reference_alone_and_with_seex_decoder(tmp_path):
    explore = bench_module("explore")
    common = ["--task", "toy_explore", "--distractors", "none", "--seeds", "0", "--root",
              str(tmp_path), "--reference", "ref"]
    alone = explore.jobs_of(explore.parse([*common, "--agents", "--no-default", "--variant",
                                           "plain:agent.precision=fp32",
                                           "--reference-decoder", "identity"]))
    assert [(j["impl"], j["variant"], j["overrides"]) for j in alone] == [
        ("reference", "plain", ["agent.precision=fp32"])]
    assert alone[0]["reference_decoder"] == "identity"
    both = explore.jobs_of(explore.parse([*common, "--agents", "plan2explore", "--control"]))
    assert [(j["impl"], j["variant"]) for j in both] == [
        ("seex", "default"), ("seex", "default-null"), ("reference", "default")]
    # the reference's own decoder leaves its job as it was (finished runs are still found)
    assert "reference_decoder" not in both[-1]
    assert both[-1]["control"] == both[1]["run_dir"] == both[0]["control"]


def test_lockstep_replays_random_episodes_and_groups_the_reference_s_parameters():
    import numpy as np
    import pytest
    import torch

    lockstep = bench_module("lockstep")
    with pytest.raises(SystemExit):
        lockstep.parse([])  # the reference checkout is needed to run
    replay, env = lockstep.random_replay("toy_explore", 2, 16, seed=3)
    episode = replay.episode(0)
    assert len(episode["image"]) == 101 and episode["is_first"][0]
    assert not episode["is_first"][1:].any()
    assert not episode["action"][0].any() and np.abs(episode["action"][1:]).max() <= 1.0
    assert replay.sample(4)["image"].shape == (4, 16, 64, 64, 3)
    state = {"wm.encoder._conv_model.0.weight": torch.ones(2, 2),
             "wm.rssm._cell._layer.bias": torch.ones(3),
             "_task_behavior.actor.dense0.weight": torch.zeros(4),
             "disagreement.ensemble.0.0.bias": torch.ones(1)}
    sizes = {g: v.numel() for g, v in lockstep.groups(state).items()}
    assert sizes == {"wm.encoder": 4, "wm.rssm": 3, "actor": 4, "disagreement": 1}
    rows = [{"update": u, "losses": {n: [1.0, 2.0] for n, _, _ in lockstep.LOSSES},
             "distance": {"actor": 1e-5 * (u + 1)}} for u in range(20)]
    table = lockstep.markdown({"rows": rows}).splitlines()
    assert [line.split(" | ")[0] for line in table[2:]] == ["| 0", "| 1", "| 2", "| 9", "| 19"]
    assert table[-1].endswith("| 2.0e-04 |")


def test_headings_average_the_actions_of_each_window_after_the_seed_frames(tmp_path):
    import numpy as np

    explore = bench_module("explore")
    (tmp_path / "replay").mkdir()
    (tmp_path / "config.yaml").write_text("train: {seed_frames: 200}\n")
    for index in range(5):  # two seed episodes of 100 steps, then three of the policy
        action = np.zeros((101, 2), np.float32)
        action[1:] = [index, -index]
        np.savez(tmp_path / "replay" / f"{index:06d}-101.npz", action=action)
    found = explore.headings(tmp_path, window=2)
    assert found == [{"episodes": [2, 3], "mean": [2.5, -2.5]},
                     {"episodes": [4, 4], "mean": [4.0, -4.0]}]
    row = {"label": "plan2explore", "variant": "default", "seed": 0, "headings": found}
    assert explore.heading_markdown([row], windows=1).splitlines()[-1] == (
        "| plan2explore default | 0 | (+2.50, -2.50) | (+4.00, -4.00) |")
