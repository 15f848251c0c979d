"""``precision=auto``: bf16 where the device computes it natively, fp32 elsewhere; what runs
record; snapshots resolve it again where they are loaded (``seex/machine.py``)."""

from __future__ import annotations

import json
import warnings

import pytest
import torch
from omegaconf import OmegaConf

from seex import machine
from seex.agent import load_agent_config, make_agent
from seex.cli import main
from seex.errors import SeexError

TOY = ["task=toy_reach", "distractors=none", "preset=debug", "logger.progress=false",
       "logger.tensorboard=false", "agent.precision=auto"]


@pytest.fixture
def cpu_bf16(monkeypatch):
    """Set whether the (mocked) CPU computes bf16 natively: ``cpu_bf16(True)``."""
    def set_native(native: bool) -> None:
        monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: native)
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
        monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability",
                            lambda: "AVX512" if native else "AVX2")
        monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
        machine.describe.cache_clear()

    yield set_native
    machine.describe.cache_clear()


def test_auto_is_bf16_on_a_cuda_device_that_computes_it(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda including_emulation=True:
                        not including_emulation)
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda device=None: "H100")
    precision, reason = machine.resolve_precision("auto", "cuda")
    assert precision == "bf16" and "H100" in reason
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda including_emulation=True: False)
    assert machine.resolve_precision("auto", "cuda")[0] == "fp32"
    assert machine.resolve_precision("fp16", "cuda")[0] == "fp16"


def test_auto_follows_the_cpus_native_bf16(cpu_bf16, monkeypatch):
    cpu_bf16(True)
    assert machine.resolve_precision("auto", "cpu") == (
        "bf16", f"auto: the CPU {machine.cpu_model()} computes bf16 natively")
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX2")  # oneDNN held to AVX2 kernels: emulated
    assert machine.resolve_precision("auto", "cpu")[0] == "fp32"
    cpu_bf16(False)
    precision, reason = machine.resolve_precision("auto", "cpu")
    assert precision == "fp32" and "no native bf16" in reason and "slower" in reason
    assert machine.resolve_precision("fp32", "cpu")[0] == "fp32"


def test_bf16_given_on_a_cpu_without_it_runs_with_one_warning(cpu_bf16):
    cpu_bf16(False)
    config = load_agent_config("debug", "dreamer", "toy", ["precision=bf16"])
    with pytest.warns(UserWarning, match="without native bf16.*slower than fp32") as caught:
        agent = make_agent(config, 2)
    assert len(caught) == 1 and agent.precision == "bf16"
    cpu_bf16(True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert make_agent(config, 2).precision == "bf16"  # native: no warning


def test_fp16_on_a_cpu_and_unknown_precisions_are_refused():
    with pytest.raises(SeexError, match="fp16 needs a CUDA device"):
        make_agent(load_agent_config("debug", "dreamer", "toy", ["precision=fp16"]), 2)
    with pytest.raises(SeexError, match=r"precision='fp8'.*\['auto', 'fp32', 'bf16', 'fp16'\]"):
        load_agent_config("debug", "dreamer", "toy", ["precision=fp8"])


def test_auto_is_the_default_of_the_small_and_paper_presets():
    for preset in ("small", "paper"):
        assert load_agent_config(preset, "seex", "walker").precision == "auto"


def test_a_bf16_snapshot_fine_tunes_on_a_cpu_without_it(cpu_bf16, tmp_path, capsys):
    """Pre-trained where auto meant bf16 (mocked native CPU), fine-tuned where it means fp32:
    each run records what it computed in, never ``auto``, and says why on its first line."""
    cpu_bf16(True)
    pretrain = tmp_path / "pt"
    assert main(["pretrain", "agent=dreamer", *TOY, "frames=300", "train.train_every=50",
                 "snapshots=[]", f"run_dir={pretrain}"]) == 0
    saved = OmegaConf.load(pretrain / "config.yaml").agent
    assert saved.precision == "bf16" and saved.precision_auto
    header = json.loads((pretrain / "metrics.jsonl").read_text().splitlines()[0])
    assert header["frame"] == 0 and header["precision"] == "bf16"
    assert header["machine"]["cpu_native_bf16"] is True
    assert "precision bf16 (auto:" in capsys.readouterr().err

    cpu_bf16(False)
    finetune = tmp_path / "ft"
    assert main(["finetune", f"snapshot={pretrain}/snapshots/snapshot_300.pt", "task=toy_reach",
                 "frames=260", "train.train_every=50", "train.eval_every=260",
                 "train.eval_episodes=1", "logger.progress=false", "logger.tensorboard=false",
                 f"run_dir={finetune}"]) == 0
    saved = OmegaConf.load(finetune / "config.yaml").agent
    assert saved.precision == "fp32" and saved.precision_auto
    assert json.loads((finetune / "result.json").read_text())["finetune_frames"] == 260
    header = json.loads((finetune / "metrics.jsonl").read_text().splitlines()[0])
    assert header["precision"] == "fp32" and "no native bf16" in header["precision_reason"]
    assert header["machine"]["cpu_native_bf16"] is False

    # resuming the pre-training run on the machine without bf16 is no "other config"
    assert main(["pretrain", "agent=dreamer", *TOY, "frames=300", "train.train_every=50",
                 "snapshots=[]", f"run_dir={pretrain}"]) == 0
    assert "already holds a finished run" in capsys.readouterr().out


def test_version_names_the_machine_and_what_auto_resolves_to(capsys):
    assert main(["--version"]) == 0
    out = capsys.readouterr().out.splitlines()
    info = json.loads(out[-1])
    assert {"cpu", "cores", "cpu_native_bf16", "torch", "seex"} <= set(info)
    assert info["cpu"] == machine.cpu_model() and info["cpu"] in out[0]
    expected = "bf16" if info["cpu_native_bf16"] else "fp32"
    assert out[1].startswith(f"precision=auto on cpu: {expected} (auto:"), out[1]
