"""``make setup`` finds a Python >= 3.11 by itself (or takes PY=), refuses anything else in one
line before creating the environment, and checks rendering without dpkg."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")


def make(folder: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-s", "--no-print-directory", *args], cwd=folder,
                          capture_output=True, text=True, timeout=60)


@pytest.fixture
def checkout(tmp_path) -> Path:
    """The Makefile and pyproject.toml alone (no environment yet)."""
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(ROOT / name, tmp_path / name)
    return tmp_path


def test_the_first_python_of_at_least_3_11_is_taken(checkout):
    shown = make(checkout, "--eval", "show: ; @echo $(PY)", "show",
                 f"PY_CANDIDATES=python3.99 {sys.executable}")
    assert shown.stdout.strip() == shutil.which(sys.executable)


@pytest.mark.parametrize(("args", "named"), [
    (["PY_CANDIDATES=python3.99 python3.98"], "no Python >= 3.11 found (tried python3.99"),
    (["PY=/bin/true"], "PY=/bin/true is not a Python >= 3.11"),
])
def test_no_usable_python_is_one_line_and_creates_nothing(checkout, args, named):
    done = make(checkout, "setup", *args)
    assert done.returncode != 0 and named in done.stdout
    assert not (checkout / ".venv").exists()


def test_rendering_is_checked_by_seex_not_dpkg():
    text = (ROOT / "Makefile").read_text()
    assert "dpkg" not in text and "python3.11\n" not in text
    assert "ensure_gl_backend" in text
