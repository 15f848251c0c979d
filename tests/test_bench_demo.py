"""bench/demo.py's criterion, table and refusals (its fresh-clone demo runs are a benchmark:
about half an hour per seed on a 2-core CPU, not part of the tests)."""

import json

import pytest

from tests.benchtools import bench_module

ROW = {"seed": 1, "commit": "abc", "setup_seconds": 90.0, "demo_seconds": 25 * 60.0,
       "mask_iou": 0.45, "all_ones_iou": 0.1, "mask_area": 0.08, "score": 0.04,
       "pretrain_frames": 10000}


def test_the_criterion_needs_the_iou_within_the_machines_time_limit():
    demo = bench_module("demo")
    assert demo.passes(ROW, native_bf16=False)
    assert not demo.passes({**ROW, "mask_iou": 0.39}, native_bf16=False)
    assert not demo.passes(ROW, native_bf16=True)  # 25 minutes: over the 20 with native bf16
    assert not demo.passes({**ROW, "demo_seconds": 36 * 60.0}, native_bf16=False)


def test_the_table_names_each_seed_and_its_verdict(tmp_path, capsys):
    demo = bench_module("demo")
    result = {"machine": {"cpu_native_bf16": False},
              "rows": [ROW, {**ROW, "seed": 2, "mask_iou": 0.01}]}
    path = tmp_path / "demo.json"
    path.write_text(json.dumps(result))
    assert demo.main(["--table", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2] == ("| 1 | 25.0 min | 1.5 min | 0.450 | 0.100 | 0.080 | 0.040 | met |")
    assert lines[3].startswith("| 2 |") and lines[3].endswith("| not met |")


def test_an_existing_clone_folder_is_refused_not_reused(tmp_path):
    demo = bench_module("demo")
    (tmp_path / "s0").mkdir()
    with pytest.raises(SystemExit, match="s0 exists; remove it"):
        demo.run_seed(0, tmp_path, tmp_path / "results")
