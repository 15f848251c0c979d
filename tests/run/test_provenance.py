"""Every run records the seex version and git commit it ran with, and runs from a video folder
get a safe folder name; neither needs a training run to check."""

import re
import subprocess
from pathlib import Path

from omegaconf import OmegaConf

from seex import __version__
from seex.machine import source_commit
from seex.run.hydra_app import compose
from seex.run.rundir import provenance, write_config

ROOT = Path(__file__).resolve().parents[2]


def _git(*args: str, cwd: Path) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_the_commit_of_this_checkout_or_unknown():
    commit = source_commit()
    if (ROOT / ".git").exists():
        head = _git("rev-parse", "HEAD", cwd=ROOT)
        dirty = _git("status", "--porcelain", "--untracked-files=no", cwd=ROOT)
        assert commit == head + ("-dirty" if dirty else "")
    else:
        assert commit == "unknown"


def test_outside_a_checkout_or_inside_another_project_the_commit_is_unknown(tmp_path):
    assert source_commit(tmp_path) == "unknown"  # no git repository
    _git("init", "-q", cwd=tmp_path)
    _git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "--allow-empty", "-m", "x",
         cwd=tmp_path)
    (tmp_path / "site-packages").mkdir()
    assert source_commit(tmp_path / "site-packages") == "unknown"  # another project's commit
    assert re.fullmatch(r"[0-9a-f]{40}", source_commit(tmp_path))


def test_config_yaml_names_version_and_commit_on_its_first_line(tmp_path):
    write_config(tmp_path, {"seed": 3})
    first, *rest = (tmp_path / "config.yaml").read_text().splitlines()
    assert first == f"# {provenance()}"
    assert f"seex {__version__}, git commit {source_commit()}" in first
    assert OmegaConf.load(tmp_path / "config.yaml") == {"seed": 3}


def test_a_video_path_as_distractors_is_one_safe_folder_of_the_default_run_dir(tmp_path):
    def run_dir(distractors: str) -> Path:
        return Path(compose("pretrain", ["task=toy_reach", f"distractors={distractors}"]).run_dir)

    folder = run_dir(f"gray:{tmp_path}/Kinetics train/driving car/")
    assert folder.parts[:4] == ("runs", "pretrain", "seex", "toy_reach") and len(folder.parts) == 6
    assert re.fullmatch(r"gray-driving_car-[0-9a-f]{6}", folder.parts[4])
    other = run_dir(f"gray:{tmp_path}/elsewhere/driving car")
    assert other.parts[4] != folder.parts[4] and other.parts[4].startswith("gray-driving_car-")
    assert run_dir("driving").parts[4] == "driving"
    clip = run_dir(str(tmp_path / "clip.mp4"))
    assert re.fullmatch(r"clip-[0-9a-f]{6}", clip.parts[4])
