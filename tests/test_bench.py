"""Smoke tests of the benchmarks (``bench/*.py``): each runs at a tiny size in a subprocess and
writes its JSON, whose keys are checked and whose numbers must be positive (or, for
differences, finite). No timing is asserted. ``bench/separation.py`` has its own test."""

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from seex.agent import agent_names

ROOT = Path(__file__).resolve().parents[1]


def run_bench(script: str, out: Path, *args: str, timeout: float = 300) -> dict:
    """Run ``bench/<script>`` with one thread and ``--out``; returns the JSON it wrote. The
    timeout only catches a hang: on a busy machine the update benchmark of every agent (a child
    process per agent for its peak memory) took over 120 s."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, str(ROOT / "bench" / script), *args,
                             "--out", str(out)], cwd=ROOT, env=env, capture_output=True,
                            text=True, timeout=timeout)
    assert result.returncode == 0, result.stdout + result.stderr
    return json.loads(out.read_text())


def positive(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value) and value > 0


def finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def test_update_times_every_agent_with_its_phases_peak_and_ratios(tmp_path):
    specs = ["all", "seex:extrinsic", "seex@intrinsic.heads=10"]
    data = run_bench("update.py", tmp_path / "update.json", "--presets", "debug", "--agents",
                     *specs, "--repeats", "1", "--warmup", "1", "--threads", "1")
    assert data["machine"]
    rows = data["results"]["debug"]
    assert set(rows) == {*agent_names(), "seex:extrinsic", "seex@intrinsic.heads=10"}
    for spec, row in rows.items():
        for key in ("ms_per_update", "ms_world_model", "ms_behavior", "peak_mb"):
            assert positive(row[key]), (spec, key, row[key])
        for key in ("ms_intrinsic", "ms_intrinsic_reward"):
            assert finite(row[key]) and row[key] >= 0, (spec, key, row[key])
        if row["reward"] == "intrinsic":  # the heads are trained and label imagination
            assert positive(row["ms_intrinsic"]) and positive(row["ms_intrinsic_reward"]), spec
        assert row["batch"] == [2, 8] and row["repeats"] == 1
    assert rows["seex@intrinsic.heads=10"]["overrides"] == ["intrinsic.heads=10"]
    for ratio in ("seex_over_dreamer", "seex_over_dreamer_same_reward",
                  "seex_over_plan2explore", "intrinsic_k10_over_k5", "update_k10_over_k5"):
        assert positive(data[ratio]["debug"]), ratio


def bench_module(name: str):
    """``bench/<name>.py`` imported in this process (its sibling ``peak`` importable)."""
    folder = str(ROOT / "bench")
    sys.path.insert(0, folder)
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{name}", f"{folder}/{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(folder)
    return module


def test_update_agent_specs_and_merging(tmp_path):
    update = bench_module("update")
    args = update.parse(["--agents", "seex,all", "seex@intrinsic.heads=10@intrinsic.layers=2"])
    assert args.agents == ["seex", *[n for n in agent_names() if n != "seex"],
                           "seex@intrinsic.heads=10@intrinsic.layers=2"]
    assert update.parse([]).agents == update.DEFAULT_AGENTS
    assert update.parse_spec("seex:extrinsic@intrinsic.heads=10") == (
        "seex", "extrinsic", ["intrinsic.heads=10"])
    out = tmp_path / "update.json"
    out.write_text(json.dumps({"machine": "here", "results": {"small": {"seex": {}}}}))
    assert update.previous_results(out, "here") == {"small": {"seex": {}}}
    assert update.previous_results(out, "elsewhere") == {}  # never mixes machines
    assert update.previous_results(tmp_path / "missing.json", "here") == {}


def test_collect_measures_one_and_two_workers_and_their_ratio(tmp_path):
    data = run_bench("collect.py", tmp_path / "collect.json", "--task", "toy_reach",
                     "--preset", "debug", "--workers", "1", "2", "--steps", "8",
                     "--threads", "1")
    assert set(data["steps_per_second"]) == {"1", "2"}
    assert all(positive(v) for v in data["steps_per_second"].values())
    assert data["ratio_over_first"]["1"] == 1.0
    assert positive(data["envs2_over_envs1"])


def test_pipeline_reports_frames_per_second_and_time_shares(tmp_path):
    data = run_bench("pipeline.py", tmp_path / "pipeline.json", "--task", "toy_reach",
                     "--preset", "debug", "--frames", "400", "--log-every", "100",
                     "--render", "fast", "--threads", "1")
    row = data["results"]["fast"]
    for key in ("fps", "fps_seeding", "act_share", "env_share", "update_share"):
        assert positive(row[key]), key
    assert finite(row["other_share"])
    assert sum(row[f"{p}_share"] for p in ("act", "env", "update", "other")) == pytest.approx(1)
    assert data["fps_ratio"] == {}


def test_pipeline_measures_a_baseline_commit_from_a_temporary_worktree(tmp_path):
    baseline = "4876446"  # the first pipeline that logged its speed (make bench's baseline)
    known = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet",
                            f"{baseline}^{{commit}}"], capture_output=True, text=True)
    if known.returncode != 0:
        pytest.skip(f"{baseline} is not in this checkout's history")
    trees = subprocess.run(["git", "-C", str(ROOT), "worktree", "list"], capture_output=True,
                           text=True, check=True).stdout
    data = run_bench("pipeline.py", tmp_path / "pipeline.json", "--task", "toy_reach",
                     "--preset", "debug", "--frames", "400", "--log-every", "100",
                     "--render", "fast", "--threads", "1", "--baseline-commit", baseline)
    old, new = data["baseline"]["results"]["fast"], data["results"]["fast"]
    assert data["baseline"]["commit"] == known.stdout.strip()
    assert not Path(old["seex_file"]).is_relative_to(ROOT)  # the worktree's seex ran there
    assert Path(old["seex_file"]).parts[-2:] == ("seex", "__init__.py")
    assert Path(new["seex_file"]) == ROOT / "seex" / "__init__.py"
    for key in ("fps", "act_share", "env_share", "update_share"):
        assert positive(old[key]) and positive(new[key]), key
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


def test_update_rounds_take_medians_and_report_each_rounds_ratio(tmp_path):
    data = run_bench("update.py", tmp_path / "update.json", "--presets", "debug", "--agents",
                     "seex", "dreamer", "--repeats", "1", "--warmup", "1", "--threads", "1",
                     "--rounds", "2")
    rows = data["results"]["debug"]
    assert rows["seex"]["rounds"] == rows["dreamer"]["rounds"] == 2
    spread = data["seex_over_dreamer_rounds"]["debug"]
    assert len(spread) == 2 and spread == sorted(spread) and all(positive(r) for r in spread)
    seex, dreamer = rows["seex"]["ms_per_update"], rows["dreamer"]["ms_per_update"]
    assert data["seex_over_dreamer"]["debug"] == pytest.approx(seex / dreamer)


def test_decoder_bench_times_both_bias_placements(tmp_path):
    data = run_bench("decoder.py", tmp_path / "decoder.json", "--preset", "debug", "--frames",
                     "4", "--repeats", "2")
    rows = data["forward_backward"]
    assert set(rows) == {"3ch_fp32", "3ch_bf16", "6ch_fp32", "6ch_bf16"}
    for row in rows.values():
        assert positive(row["ms_seex"]) and positive(row["ms_sequential"])
        assert row["sequential_over_seex"] == pytest.approx(row["ms_sequential"] / row["ms_seex"])


def test_update_round_times_the_agents_in_turn(monkeypatch):
    update = bench_module("update")
    order = []
    timed = update.timed_update

    def recording(agent, batch, reward):
        order.append(id(agent))
        return timed(agent, batch, reward)

    monkeypatch.setattr(update, "timed_update", recording)
    args = update.parse(["--presets", "debug", "--agents", "seex,dreamer", "--repeats", "3",
                         "--warmup", "1", "--threads", "1"])
    rows = update.measure_round("debug", args.agents, args, {"seex": (1.0, "x"),
                                                             "dreamer": (2.0, "x")})
    first, second = order[0], order[1]
    assert first != second
    assert order == [first, second] + [first, second] * 3  # warm-ups, then alternating
    assert rows["seex"]["peak_mb"] == 1.0 and rows["dreamer"]["peak_mb"] == 2.0
    assert rows["seex"]["repeats"] == 3 and positive(rows["dreamer"]["ms_per_update"])


def test_faults_bench_compares_kept_memory_with_glibc_defaults(tmp_path):
    data = run_bench("faults.py", tmp_path / "faults.json", "--preset", "debug", "--updates",
                     "2", "--threads", "1")
    assert set(data["results"]) == {"kept", "glibc_defaults"}
    for row in data["results"].values():
        assert len(row["faults"]) == len(row["seconds"]) == 2
        assert all(positive(s) for s in row["seconds"]) and positive(row["peak_mb"])


def test_gpu_bench_cpu_path_times_the_updates_and_a_pretraining_with_workers(tmp_path):
    data = run_bench("gpu.py", tmp_path / "gpu.json", "--device", "cpu", "--preset", "debug",
                     "--task", "toy_reach", "--frames", "400", "--log-every", "100",
                     "--render", "fast", "--repeats", "1", "--warmup", "1", "--threads", "1",
                     timeout=300)
    assert data["device_name"] and data["device"] == "cpu"
    rows = data["update"]["results"]["debug"]
    assert set(rows) == {"seex", "dreamer", "plan2explore"}
    for spec, row in rows.items():
        assert row["precision"] == "bf16", spec
        for key in ("ms_per_update", "ms_world_model", "ms_behavior", "peak_mb"):
            assert positive(row[key]), (spec, key, row[key])
    assert positive(data["update"]["seex_over_dreamer"]["debug"])
    assert positive(data["update"]["seex_over_plan2explore"]["debug"])
    run = data["pipeline"]["results"]["fast"]
    assert data["pipeline"]["args"]["envs"] == 2 and data["pipeline"]["args"]["device"] == "cpu"
    for key in ("fps", "updates_per_second", "act_share", "env_share", "update_share"):
        assert positive(run[key]), key
    target = data["target"]
    assert target["target_ms"] == 100 and target["met"] is None  # judged at paper on CUDA only
    assert target["seex_ms"] == rows["seex"]["ms_per_update"]
    assert data["pretrain_2m_hours"]["at_measured_fps"] == pytest.approx(
        2e6 / run["fps"] / 3600)
    assert all(positive(data["seconds"][k]) for k in ("update", "pipeline", "total"))


def test_gpu_bench_refuses_cuda_without_a_gpu(tmp_path, monkeypatch):
    gpu = bench_module("gpu")
    monkeypatch.setattr(gpu.torch.cuda, "is_available", lambda: False)
    with pytest.raises(SystemExit, match="CUDA is not available.*--device cpu"):
        gpu.main(["--out", str(tmp_path / "gpu.json")])
    assert not (tmp_path / "gpu.json").exists()
    assert gpu.slug("NVIDIA H100 80GB HBM3") == "nvidia-h100-80gb-hbm3"
