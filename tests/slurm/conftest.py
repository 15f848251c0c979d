"""The cluster path: tests marked ``slurm`` run against a real SLURM scheduler.

``make slurm-local`` brings one up on this machine; ``make test-slurm`` runs the marked tests
(``SEEX_TEST_SLURM=1``: with no node up they fail, never skip). ``make test`` deselects them
(``-m "not slurm"``); the unmarked tests here check the launchers without a scheduler.
"""

import os
import shutil
import subprocess

import pytest


def slurm_problem() -> str:
    """Why no SLURM job can run here (empty when a node is up)."""
    if shutil.which("sinfo") is None:
        return "no SLURM here (no sinfo); run: make slurm-local"
    states = subprocess.run(["sinfo", "-h", "-o", "%t"], capture_output=True, text=True)
    if states.returncode != 0:
        return f"SLURM does not answer ({states.stderr.strip()}); run: make slurm-local"
    if not {"idle", "mix", "alloc"} & set(states.stdout.split()):
        return f"no SLURM node is up (states: {states.stdout.split()}); run: make slurm-local"
    return ""


@pytest.fixture(autouse=True)
def _scheduler(request):
    """A test marked ``slurm`` needs a node up: it fails without one under make test-slurm,
    and is skipped (with the reason) elsewhere."""
    if request.node.get_closest_marker("slurm") is None:
        return
    problem = slurm_problem()
    if problem and os.environ.get("SEEX_TEST_SLURM") == "1":
        pytest.fail(problem)
    if problem:
        pytest.skip(problem)
