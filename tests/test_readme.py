"""The README's Python quick start runs as written (in a fresh process, from the checkout)."""

import ast
import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_python() -> str:
    """The one ```python block of the README."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) == 1, f"expected one python block in README.md, found {len(blocks)}"
    return blocks[0]


def test_readme_quick_start_collects_an_episode_and_updates_the_agent():
    code = readme_python()
    assert "make_env(" in code and "make_agent(" in code and "agent.update(" in code
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    printed = ast.literal_eval(result.stdout.strip().splitlines()[-1])  # its metrics
    assert {"wm/recon", "wm/exo_rec", "wm/endo/kl", "wm/exo/kl"} <= set(printed)
    assert all(math.isfinite(value) for value in printed.values())
    assert printed["wm/recon"] > 0
