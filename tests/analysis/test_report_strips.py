"""A separation result's reconstruction strip (``seex analyze separation strip=...``) in the
report: copied next to the page and shown under the separation table."""

from __future__ import annotations

import json

import numpy as np
from PIL import Image

from seex.cli import main
from tests.analysis.test_report import fake_run


def test_separation_strip_is_copied_and_shown(tmp_path):
    root = tmp_path / "runs"
    fake_run(root, "seex", "walker_walk", 0, 0.5)
    pixels = np.random.default_rng(0).integers(0, 255, (6 * 64, 4 * 64, 3)).astype(np.uint8)
    Image.fromarray(pixels).save(root / "masks.png")
    for name, strip in (("with.json", "masks.png"), ("missing.json", "gone.png")):
        (root / name).write_text(json.dumps({
            "snapshot": "s.pt", "task": "walker_walk", "policy": "agent", "episodes": 1,
            "mask_iou": 0.4567, "agent_area": 0.1, "strip": strip}))
    out = tmp_path / "report"
    assert main(["report", f"runs={root}/**/result.json", f"out={out}", "reps=100"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    figures = {s["file"].rsplit("/", 1)[-1]: s["strip_figure"]
               for s in summary["analyses"]["separation"]}
    assert figures["missing.json"] is None
    copied = out / figures["with.json"]
    np.testing.assert_array_equal(np.asarray(Image.open(copied)), pixels)
    page = (out / "index.html").read_text()
    assert f'src="{figures["with.json"]}"' in page and "true agent mask" in page
    assert page.count("<figure><img") >= 1 and "gone.png" not in page
