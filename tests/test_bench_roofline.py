"""The roofline and scaling benchmarks (``bench/roofline.py``, ``bench/scaling.py``): the FLOP
count against hand counts, the stages' bookkeeping, the replay of an op's signature, and each
script's CPU smoke run at the ``debug`` preset. No timing is asserted."""

import math

import pytest
import torch
from benchtools import bench_module, finite, positive, run_bench
from torch.utils.flop_counter import FlopCounterMode

from seex.agent import load_agent_config, make_agent

roofline = bench_module("roofline")


@pytest.fixture(scope="module")
def agent():
    torch.manual_seed(0)
    return make_agent(load_agent_config("debug", "seex", "walker"), 6)


def test_hand_count_of_the_first_convolution_and_linear_layer(agent):
    checks = roofline.hand_check(agent)
    encoder = agent.world_model.endo.encoder
    conv = next(m for m in encoder.modules() if isinstance(m, torch.nn.Conv2d))
    side = (64 - conv.kernel_size[0]) // conv.stride[0] + 1  # valid padding: 64 -> 31
    forward = 2 * 2 * conv.out_channels * side * side * conv.in_channels * conv.kernel_size[0] ** 2
    assert checks["conv"]["counted"] == {"forward": forward, "backward": 2 * forward}
    linear = next(m for m in agent.world_model.modules() if isinstance(m, torch.nn.Linear))
    forward = 2 * 8 * linear.in_features * linear.out_features
    assert checks["linear"]["counted"] == {"forward": forward, "backward": 2 * forward}


def test_in_place_products_are_counted_as_their_out_of_place_forms():
    a, b, c = torch.randn(3, 4), torch.randn(4, 5), torch.zeros(3, 5)
    batched = (torch.randn(2, 3, 4), torch.randn(2, 4, 5), torch.zeros(2, 3, 5))
    with FlopCounterMode(display=False) as plain:  # torch's own table misses them
        c.addmm_(a, b)
    assert plain.get_total_flops() == 0
    with FlopCounterMode(display=False, custom_mapping=roofline.IN_PLACE) as counter:
        c.addmm_(a, b)
        batched[2].baddbmm_(batched[0], batched[1])
    assert counter.get_total_flops() == 2 * 3 * 4 * 5 * 3  # one addmm, a batch of 2 baddbmm


def test_each_flop_belongs_to_the_innermost_stage_open():
    with FlopCounterMode(display=False) as counter:
        meter = roofline.Meter("cpu", counter)
        with meter.stage("outer"):
            torch.mm(torch.randn(2, 3), torch.randn(3, 4))
            with meter.stage("inner"):
                torch.mm(torch.randn(5, 6), torch.randn(6, 7))
            torch.mm(torch.randn(2, 3), torch.randn(3, 4))
    assert dict(meter.flops["outer"]) == {"aten.mm": 2 * (2 * 2 * 3 * 4)}
    assert dict(meter.flops["inner"]) == {"aten.mm": 2 * 5 * 6 * 7}
    assert set(meter.seconds) == {"outer", "inner"}


def test_a_signature_is_replayed_with_its_shapes_strides_and_dtype():
    weight = torch.randn(7, 5).t()  # a transposed view
    bias = torch.randn(1, 7).expand(3, 7)  # stride 0
    for tensor in (weight, bias, torch.zeros(2, 3, dtype=torch.bfloat16)):
        again = roofline.materialise(roofline.spec(tensor))
        assert (again.shape, again.stride(), again.dtype) == (
            tensor.shape, tensor.stride(), tensor.dtype)
    assert roofline.materialise(roofline.spec([1, (2, 3)])) == [1, [2, 3]]


def test_roofline_of_two_agents_at_debug(tmp_path):
    data = run_bench("roofline.py", tmp_path / "roofline.json", "--preset", "debug",
                     "--agents", "seex", "dreamer", "--repeats", "1", "--op-repeats", "1",
                     "--square", "128", "--threads", "1")
    assert data["device_name"] and positive(data["peaks"]["square_fp32_gflops"])
    for key in ("square_bf16_gflops", "bandwidth_gbs", "tiny_op_us"):
        assert positive(data["peaks"][key]), key
    rows = data["results"]["debug"]
    for spec, row in rows.items():
        stages, whole = row["stages"], row["update"]
        assert set(stages) == set(roofline.STAGES) and row["precision"] == "fp32"
        assert sum(s["gflop"] for s in stages.values()) == pytest.approx(whole["gflop"])
        assert sum(s["ms"] for s in stages.values()) == pytest.approx(whole["ms"])
        for name in ("world_model_forward", "world_model_backward", "reward", "behavior"):
            stage = stages[name]
            assert positive(stage["gflop"]) and positive(stage["peak_gflops"]), (spec, name)
            assert positive(stage["efficiency"]) and finite(stage["unexplained_ms"])
            assert stage["gflop"] == pytest.approx(sum(stage["flops_by_op"].values()) / 1e9)
        assert "aten.convolution_backward" in stages["world_model_backward"]["flops_by_op"]
        assert positive(whole["efficiency"]) and positive(whole["square_efficiency"])
        assert whole["top_other"] and positive(whole["other_gb"]), spec
        assert row["hand_check"]["conv"]["hand"] == row["hand_check"]["conv"]["counted"]
    assert positive(rows["seex"]["stages"]["intrinsic"]["gflop"])  # the heads are trained
    assert rows["dreamer"]["stages"]["intrinsic"]["gflop"] == 0  # it has none
    assert rows["seex"]["update"]["gflop"] > rows["dreamer"]["update"]["gflop"]


def test_scaling_fits_an_exponent_per_factor_and_plots(tmp_path):
    plot = tmp_path / "scaling.png"
    data = run_bench("scaling.py", tmp_path / "scaling.json", "--preset", "debug",
                     "--factors", "batch", "heads", "--multipliers", "1", "2", "--repeats", "1",
                     "--threads", "1", "--plot", str(plot))
    assert [p["value"] for p in data["points"]["batch"]] == [2, 4]
    assert [p["value"] for p in data["points"]["heads"]] == [5, 10]
    assert data["exponents"]["batch"]["flops"] == pytest.approx(1.0, abs=0.05)  # B·T rows
    for factor, slopes in data["exponents"].items():
        assert finite(slopes["time"]) and finite(slopes["flops"]), factor
    assert plot.stat().st_size > 10_000
    # the image factor merged in: the other factors kept, its exponent fitted on pixels
    merged = run_bench("scaling.py", tmp_path / "scaling.json", "--preset", "debug",
                       "--factors", "image", "--image-sizes", "64", "80", "--repeats", "1",
                       "--threads", "1", "--merge", "--plot", str(plot))
    assert set(merged["points"]) == {"batch", "heads", "image"}
    assert merged["points"]["batch"] == data["points"]["batch"]
    assert [(p["value"], p["work"]) for p in merged["points"]["image"]] == [(64, 4096),
                                                                          (80, 6400)]
    small, large = (p["gflop"] for p in merged["points"]["image"])
    assert merged["exponents"]["image"]["flops"] == pytest.approx(
        math.log(large / small) / math.log(6400 / 4096))
    scaling = bench_module("scaling")
    before = (tmp_path / "scaling.json").read_text()
    with pytest.raises(SystemExit, match="measured differently.*repeats 1 here 2"):
        scaling.main(["--preset", "debug", "--factors", "image", "--repeats", "2", "--merge",
                      "--threads", "1", "--out", str(tmp_path / "scaling.json"), "--plot", ""])
    assert (tmp_path / "scaling.json").read_text() == before


def test_scaling_refuses_points_that_do_not_differ(tmp_path):
    scaling = bench_module("scaling")
    with pytest.raises(SystemExit, match="one value only.*--multipliers"):
        scaling.main(["--preset", "debug", "--multipliers", "1", "1.1", "--factors", "batch",
                      "--out", str(tmp_path / "s.json"), "--plot", ""])
    assert not (tmp_path / "s.json").exists()
