"""``seex demo`` end to end at the debug preset on toy_reach: every phase runs, the summary,
the strip (six rows) and the report page that shows it are written, and the IoU is printed."""

import json

import pytest
from PIL import Image

from seex.cli import main


def test_demo_runs_every_phase_and_points_to_its_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", f"out={out}", "task=toy_reach", "preset=debug", "pretrain_frames=600",
                 "train_every=20", "finetune_frames=400", "finetune_seed_frames=200",
                 "eval_episodes=1",
                 "separation_episodes=1"]) == 0
    captured = capsys.readouterr()
    printed = captured.out
    # it says what it will run, then, from the first measured updates, how long it expects
    assert "20 pre-training updates, 20 fine-tuning updates" in printed
    assert printed.index("seex demo: expect about") < printed.index("seex finetune")
    assert "s per update on this machine (measured)" in captured.err
    for command in ("seex pretrain", "train.train_every=20", "seex finetune",
                    "train.seed_frames=200",
                    "seex analyze separation", "seex report"):
        assert command in printed
    summary = json.loads((out / "summary.json").read_text())
    assert 0.0 <= summary["separation"]["mask_iou"] <= 1.0
    assert f"mask IoU with the true agent mask: {summary['separation']['mask_iou']:.3f}" \
        in printed
    assert str(out / "report" / "index.html") in printed
    with Image.open(out / "separation.png") as strip:
        assert strip.size[1] == 6 * 64
    page = (out / "report" / "index.html").read_text()
    assert "true agent mask" in page and 'src="strips/separation_0.png"' in page
    assert (out / "report" / "strips" / "separation_0.png").is_file()
    assert summary["finetune"]["task"] == "toy_reach"


def test_demo_seed_frames_default_to_the_presets_and_count_in_the_updates(tmp_path):
    from seex.demo import DemoConfig, _updates, demo, pretrain_options
    from seex.errors import SeexError

    default = DemoConfig()  # the small preset's 2000 seed frames: (8000 - 2000) / 6 updates
    assert _updates(default)[0] == 1000
    assert not any(o.startswith("train.seed_frames=") for o in pretrain_options(default, tmp_path))
    more = DemoConfig(pretrain_frames=10000, seed_frames=4000)
    assert _updates(more)[0] == 1000
    assert "train.seed_frames=4000" in pretrain_options(more, tmp_path)
    with pytest.raises(SeexError, match="seed_frames=-1 must be >= 0"):
        demo([f"out={tmp_path / 'bad'}", "seed_frames=-1"])
    assert not (tmp_path / "bad").exists()
