"""Smoke test of ``bench/grounded_probe.py`` at a tiny size: it writes every variant's numbers
beside the machine, appends to its file, prints the table, and refuses bad input in one line."""

import json
import subprocess
import sys

from benchtools import ROOT, finite, run_bench

TINY = ["--episodes", "1", "--held-out", "1", "--swap-episodes", "1", "--threads", "1"]
KEYS = {"kl", "inverse", "chance", "random_pred_norm", "random_action_norm", "swap_pred_norm",
        "r2_agent", "r2_lookalike"}


def _probe(*args):
    return subprocess.run([sys.executable, str(ROOT / "bench" / "grounded_probe.py"), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_the_probe_records_each_variant_and_its_control(tmp_path):
    out = tmp_path / "probe.json"
    small = "steps=3,batch=8,K=2,depth=4,warmup=1"
    data = run_bench("grounded_probe.py", out, *TINY, "--variant", f"a:{small},free_nats=2,beta=1",
                     "--variant", f"z:{small},zero_actions=true,shift=2")
    assert set(data["variants"]) == {"a", "z"}
    for row in data["variants"].values():
        assert set(row["result"]) == KEYS and all(finite(v) for v in row["result"].values())
    assert data["variants"]["z"]["result"]["chance"] == 0.0  # the control's targets are 0
    assert data["variants"]["a"]["options"]["free_nats"] == 2.0
    run_bench("grounded_probe.py", out, *TINY, "--variant", f"b:{small}")  # appended
    assert set(json.loads(out.read_text())["variants"]) == {"a", "b", "z"}
    table = _probe("--table", str(out))
    assert table.returncode == 0 and "| z |" in table.stdout and "control" in table.stdout
    before = out.read_text()
    other = _probe("--episodes", "2", *TINY[2:], "--variant", f"c:{small}", "--out", str(out))
    assert other.returncode != 0 and "holds variants on other data" in other.stderr
    assert out.read_text() == before


def test_bad_input_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "probe.json"
    for args, words in ((["--variant", "a:steps=x"], "steps must be a int"),
                        (["--variant", "a:nope=1"], "unknown option 'nope=1'"),
                        (["--variant", ":steps=1"], "NAME may not be empty"),
                        (["--table", str(out)], "no such file")):
        result = _probe(*TINY, *args, "--out", str(out))
        assert result.returncode != 0 and words in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not out.exists()
