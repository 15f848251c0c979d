"""What the benchmark tests share: run a ``bench/*.py`` script at a tiny size, import one, check
its numbers. (Not a test file: ``tests/test_bench*.py`` import it.)"""

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MACHINE = {"cpu", "cores", "cpu_native_bf16", "torch", "torch_threads"}


def run_bench(script: str, out: Path, *args: str, timeout: float = 300) -> dict:
    """Run ``bench/<script>`` with one thread and ``--out``; returns the JSON it wrote. The
    timeout only catches a hang: on a busy machine the update benchmark of every agent (a child
    process per agent for its peak memory) took over 120 s."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, str(ROOT / "bench" / script), *args,
                             "--out", str(out)], cwd=ROOT, env=env, capture_output=True,
                            text=True, timeout=timeout)
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(out.read_text())
    assert MACHINE <= set(data["machine"]), data["machine"]  # every number names its machine
    return data


def positive(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value) and value > 0


def finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)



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
