"""Smoke tests of the environment, collection, training-loop and kernel benchmarks
(``bench/*.py``): each runs at a tiny size in a subprocess and writes its JSON, whose keys are
checked and whose numbers must be positive (or, for differences, finite). No timing is asserted.
In a file of their own so that ``pytest -n 2 --dist loadfile`` runs them beside the update
benchmarks' tests (``tests/test_bench.py``)."""

import subprocess
from pathlib import Path

import pytest
from benchtools import ROOT, finite, positive, run_bench


def test_collect_measures_one_and_two_workers_and_their_ratio(tmp_path):
    data = run_bench("collect.py", tmp_path / "collect.json", "--task", "toy_reach",
                     "--preset", "debug", "--workers", "1", "2", "--steps", "8",
                     "--threads", "1")
    assert set(data["steps_per_second"]) == {"1", "2"}
    assert all(positive(v) for v in data["steps_per_second"].values())
    assert data["ratio_over_first"]["1"] == 1.0
    assert positive(data["envs2_over_envs1"])


PIPELINE = ["--task", "toy_reach", "--preset", "debug", "--frames", "400", "--log-every", "100",
            "--render", "fast", "--threads", "1"]


def _check_pipeline_row(row: dict) -> None:
    for key in ("fps", "fps_seeding", "act_share", "env_share", "update_share"):
        assert positive(row[key]), key
    assert finite(row["other_share"])
    assert sum(row[f"{p}_share"] for p in ("act", "env", "update", "other")) == pytest.approx(1)


def test_pipeline_reports_speed_and_shares_and_measures_a_baseline_commit(tmp_path):
    """One pipeline run with a baseline (the checkout's and the baseline's rows), or, where the
    baseline commit is not in this checkout's history (a shallow clone), the checkout's alone."""
    baseline = "4876446"  # the first pipeline that logged its speed (make bench's baseline)
    known = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet",
                            f"{baseline}^{{commit}}"], capture_output=True, text=True)
    if known.returncode != 0:
        data = run_bench("pipeline.py", tmp_path / "pipeline.json", *PIPELINE)
        _check_pipeline_row(data["results"]["fast"])
        assert data["fps_ratio"] == {}
        return
    trees = subprocess.run(["git", "-C", str(ROOT), "worktree", "list"], capture_output=True,
                           text=True, check=True).stdout
    data = run_bench("pipeline.py", tmp_path / "pipeline.json", *PIPELINE,
                     "--baseline-commit", baseline)
    old, new = data["baseline"]["results"]["fast"], data["results"]["fast"]
    _check_pipeline_row(new)
    assert data["baseline"]["commit"] == known.stdout.strip()
    assert not Path(old["seex_file"]).is_relative_to(ROOT)  # the worktree's seex ran there
    assert Path(old["seex_file"]).parts[-2:] == ("seex", "__init__.py")
    assert Path(new["seex_file"]) == ROOT / "seex" / "__init__.py"
    for key in ("fps", "act_share", "env_share", "update_share"):
        assert positive(old[key]), key
    assert data["fps_over_baseline"]["fast"] == pytest.approx(new["fps"] / old["fps"])
    assert not Path(old["seex_file"]).exists()  # the worktree is gone...
    assert subprocess.run(["git", "-C", str(ROOT), "worktree", "list"], capture_output=True,
                          text=True, check=True).stdout == trees  # ...and unregistered


def test_envs_reports_steps_per_second_and_compositing(tmp_path):
    data = run_bench("envs.py", tmp_path / "envs.json", "--tasks", "walker_walk",
                     "--renders", "fast", "--steps", "2", "--toy-steps", "20")
    (row,) = data["rows"]
    assert (row["task"], row["render"]) == ("walker_walk", "fast")
    for key in ("none", "driving", "composite_ms"):
        assert positive(row[key]), key
    assert finite(row["composite_cost"])  # a difference of two speeds: either sign
    assert positive(data["toy_reach_steps_per_s"]) and data["gl_backend"]


def test_knn_reports_time_memory_and_equality_with_dense(tmp_path):
    data = run_bench("knn.py", tmp_path / "knn.json", "--points", "600", "--check", "100",
                     "--dims", "8", "--k", "4", "--memory-mb", "1", "--device", "cpu")
    assert positive(data["seconds"]) and positive(data["dense_matrix_mb"])
    assert finite(data["peak_extra_mb"]) and data["peak_extra_mb"] >= 0
    assert data["max_abs_error_vs_dense"] < 1e-4


def test_mix_times_the_four_layouts_of_the_mask_contraction(tmp_path):
    data = run_bench("mix.py", tmp_path / "mix.json", "--frames", "4", "--repeats", "2")
    assert set(data["ms_forward_backward"]) == {"bmm", "matmul", "einsum", "conv2d"}
    assert all(positive(v) for v in data["ms_forward_backward"].values())
    assert data["over_bmm"]["bmm"] == 1.0 and all(positive(v) for v in data["over_bmm"].values())
    losses = data["losses_ms_forward_backward"]
    assert set(losses) == {f"{path}_{precision}" for path in ("fused", "autograd")
                           for precision in ("bf16", "fp32")}
    assert all(positive(v) for v in losses.values())
    assert data["losses_autograd_over_fused"]["bf16"] == pytest.approx(
        losses["autograd_bf16"] / losses["fused_bf16"])


def test_heads_bench_times_the_fast_and_the_plain_reward_in_imagination(tmp_path):
    data = run_bench("heads.py", tmp_path / "heads.json", "--preset", "debug", "--starts", "12",
                     "--repeats", "2")
    assert data["starts"] == 12 and data["heads"] == 5 and data["horizon"] == 4
    ms = data["ms_forward_backward"]
    assert set(ms) == {"plain", "fast"} and all(positive(v) for v in ms.values())
    assert data["plain_over_fast"] == pytest.approx(ms["plain"] / ms["fast"])


def test_disagreement_bench_times_the_three_variants_at_a_preset(tmp_path):
    data = run_bench("disagreement.py", tmp_path / "disagreement.json", "--preset", "debug",
                     "--states", "40", "--repeats", "2")
    assert data["shape"][1] == 40 and data["shape"][0] == 5  # K of the preset, N as given
    keys = {f"{name}_{precision}_{part}" for name in ("blocked", "whole", "var")
            for precision in ("bf16", "fp32") for part in ("forward", "forward_backward")}
    assert set(data["ms"]) == keys and all(positive(v) for v in data["ms"].values())
    ratio = data["over_blocked"]["whole_over_blocked_bf16_forward_backward"]
    assert ratio == pytest.approx(data["ms"]["whole_bf16_forward_backward"]
                                  / data["ms"]["blocked_bf16_forward_backward"])
    assert len(data["over_blocked"]) == 8


def test_decoder_bench_times_both_bias_placements(tmp_path):
    data = run_bench("decoder.py", tmp_path / "decoder.json", "--preset", "debug", "--frames",
                     "4", "--repeats", "2")
    rows = data["forward_backward"]
    assert set(rows) == {"3ch_fp32", "3ch_bf16", "6ch_fp32", "6ch_bf16"}
    for row in rows.values():
        assert positive(row["ms_seex"]) and positive(row["ms_sequential"])
        assert row["sequential_over_seex"] == pytest.approx(row["ms_sequential"] / row["ms_seex"])


def test_faults_bench_compares_kept_memory_with_glibc_defaults(tmp_path):
    data = run_bench("faults.py", tmp_path / "faults.json", "--preset", "debug", "--updates",
                     "2", "--threads", "1")
    assert set(data["results"]) == {"kept", "glibc_defaults"}
    for row in data["results"].values():
        assert len(row["faults"]) == len(row["seconds"]) == 2
        assert all(positive(s) for s in row["seconds"]) and positive(row["peak_mb"])
