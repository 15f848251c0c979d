"""Smoke tests of the update benchmarks (``bench/update.py``, ``bench/gpu.py``): each runs at a
tiny size in a subprocess (or in this process) and writes its JSON, whose keys are checked and
whose numbers must be positive. No timing is asserted. The other benchmarks:
``tests/test_bench_loop.py``; ``bench/separation.py`` has its own test."""

import json

import pytest
from benchtools import bench_module, finite, positive, run_bench

from seex.agent import agent_names
from seex.machine import resolve_precision


def test_update_times_every_agent_with_its_phases_and_ratios(tmp_path):
    # the peak memory (a fresh process per agent) is checked by the rounds' test below
    specs = ["all", "seex:extrinsic", "seex@intrinsic.heads=10"]
    data = run_bench("update.py", tmp_path / "update.json", "--presets", "debug", "--agents",
                     *specs, "--repeats", "1", "--warmup", "1", "--threads", "1", "--no-peak")
    assert data["machine"]
    rows = data["results"]["debug"]
    assert set(rows) == {*agent_names(), "seex:extrinsic", "seex@intrinsic.heads=10"}
    for spec, row in rows.items():
        assert row["peak_mb"] is None, spec
        for key in ("ms_per_update", "ms_world_model", "ms_behavior"):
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


def test_update_rounds_take_medians_and_report_each_rounds_ratio_and_peaks(tmp_path):
    data = run_bench("update.py", tmp_path / "update.json", "--presets", "debug", "--agents",
                     "seex", "dreamer", "--repeats", "1", "--warmup", "1", "--threads", "1",
                     "--rounds", "2")
    rows = data["results"]["debug"]
    assert rows["seex"]["rounds"] == rows["dreamer"]["rounds"] == 2
    for spec, row in rows.items():  # each measured alone, in a fresh process
        assert positive(row["peak_mb"]) and row["peak_source"], spec
    spread = data["seex_over_dreamer_rounds"]["debug"]
    assert len(spread) == 2 and spread == sorted(spread) and all(positive(r) for r in spread)
    seex, dreamer = rows["seex"]["ms_per_update"], rows["dreamer"]["ms_per_update"]
    assert data["seex_over_dreamer"]["debug"] == pytest.approx(seex / dreamer)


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
    assert first != second  # warm-ups, then in turn, who goes first rotating
    assert order == [first, second] + [first, second, second, first, first, second]
    assert rows["seex"]["peak_mb"] == 1.0 and rows["dreamer"]["peak_mb"] == 2.0
    assert rows["seex"]["repeats"] == 3 and positive(rows["dreamer"]["ms_per_update"])


def test_gpu_bench_cpu_path_times_the_updates_and_a_pretraining_with_workers(tmp_path):
    data = run_bench("gpu.py", tmp_path / "gpu.json", "--device", "cpu", "--preset", "debug",
                     "--task", "toy_reach", "--frames", "400", "--log-every", "100",
                     "--render", "fast", "--repeats", "1", "--warmup", "1", "--threads", "1",
                     "--no-peak", "--square", "128", timeout=300)  # the peaks: the update
    # benchmark's own test
    assert data["device_name"] and data["device"] == "cpu"
    rows = data["update"]["results"]["debug"]
    assert set(rows) == {"seex", "dreamer", "plan2explore"}
    for spec, row in rows.items():
        assert row["precision"] == resolve_precision("auto", "cpu")[0], spec  # never "auto"
        assert row["peak_mb"] is None, spec
        for key in ("ms_per_update", "ms_world_model", "ms_behavior"):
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
    assert all(positive(data["seconds"][k]) for k in ("update", "pipeline", "roofline", "total"))
    lines = data["roofline"]  # the roofline of the same agents, with the device's peaks
    assert lines["device_name"] and positive(lines["peaks"]["square_bf16_gflops"])
    assert set(lines["results"]["debug"]) == set(rows)
    for spec, row in lines["results"]["debug"].items():
        assert row["precision"] == rows[spec]["precision"], spec
        assert positive(row["update"]["gflop"]) and positive(row["update"]["efficiency"]), spec


def test_gpu_bench_refuses_cuda_without_a_gpu(tmp_path, monkeypatch):
    gpu = bench_module("gpu")
    monkeypatch.setattr(gpu.torch.cuda, "is_available", lambda: False)
    with pytest.raises(SystemExit, match="CUDA is not available.*--device cpu"):
        gpu.main(["--out", str(tmp_path / "gpu.json")])
    assert not (tmp_path / "gpu.json").exists()
    assert gpu.slug("NVIDIA H100 80GB HBM3") == "nvidia-h100-80gb-hbm3"


def test_update_times_the_reference_by_its_own_phases(monkeypatch):
    update = bench_module("update")
    assert update.parse(["--reference", "ref"]).agents[-1] == "reference:plan2explore"
    assert update.parse(["--agents", "seex", "reference:dreamer", "--reference", "ref"]
                        ).agents == ["seex", "reference:dreamer"]
    with pytest.raises(SystemExit):
        update.parse(["--agents", "reference:plan2explore"])  # needs --reference DIR
    calls = []

    class Part:
        def __init__(self, name):
            self.name = name

        def update(self, *args, **kwargs):
            calls.append(self.name)
            if self.name == "behavior":
                kwargs["reward_fn"]()  # labels imagination inside its behaviour phase

    class FakeReference:  # the methods of URLB-pixels' Plan2Explore that are its phases
        wm, _task_behavior = Part("world_model"), Part("behavior")

        def update_disagreement(self):
            calls.append("intrinsic")

        def compute_intr_reward(self):
            calls.append("intrinsic_reward")

        def update(self, batch, step):
            print("Found 1 model parameters.")  # silenced
            self.wm.update(batch)
            self.update_disagreement()
            self._task_behavior.update(reward_fn=self.compute_intr_reward)

    agent = update.Reference(FakeReference())
    times = update.timed_update(agent, {}, "intrinsic")
    assert calls == ["world_model", "intrinsic", "behavior", "intrinsic_reward"]
    assert all(times[name] > 0 for name in ("total", *update.PHASES, "intrinsic_reward"))
    assert agent.updates == 1
    assert "update" not in vars(agent.agent.wm)  # the timers are gone afterwards
    assert "compute_intr_reward" not in vars(agent.agent)
