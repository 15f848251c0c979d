"""Helpers of the SLURM tests: the sweep command line, the GPU launcher's submission."""

import json
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def sweep_args(root: Path, *args: str) -> list[str]:
    """``seex sweep run grid=debug_toy root=<root> <args>`` (SeeX alone unless ``agents=``)."""
    agents = [] if any(a.startswith("agents=") for a in args) else ["agents=[seex]"]
    return [sys.executable, "-m", "seex.cli", "sweep", "run", "grid=debug_toy", *agents,
            f"root={root}", *args]


def wait_until(ready, what: str, timeout: float = 300) -> None:
    deadline = time.time() + timeout
    while not ready():
        assert time.time() < deadline, f"timed out after {timeout:.0f} s waiting for {what}"
        time.sleep(0.5)


def last_frame(run_dir: Path) -> int:
    """The last frame in ``run_dir/metrics.jsonl`` (0 before it exists)."""
    path = run_dir / "metrics.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    return max((json.loads(x)["frame"] for x in lines if x.strip().endswith("}")), default=0)


def gpu_submission(root: Path, *args: str, env: dict | None = None
                   ) -> tuple[subprocess.CompletedProcess, str, object]:
    """``seex sweep run launcher=slurm_gpu partition=debug timeout_min=90 <args>`` up to its
    submission: the sbatch script and the job pickle that Hydra and submitit wrote (a GPU-less
    scheduler refuses the script)."""
    from submitit.core.utils import DelayedSubmission

    done = subprocess.run(sweep_args(root, "launcher=slurm_gpu", "partition=debug",
                                     "timeout_min=90", *args), capture_output=True, text=True,
                          env=env, cwd=REPO)
    (script,) = (root / ".submitit").glob(".submission_file_*.sh")
    (pickle,) = (root / ".submitit").glob("*.pkl")
    return done, script.read_text(), DelayedSubmission.load(pickle)
