"""GL backend choice: auto-probe, the user's value wins, one clear error when nothing works."""

import os
import subprocess
import sys

import pytest

from seex.envs import GLBackendError, gl


@pytest.fixture
def fresh(monkeypatch):
    """Forget this process's choice and restore MUJOCO_GL / PYOPENGL_PLATFORM afterwards."""
    monkeypatch.setattr(gl, "_chosen", None)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    return monkeypatch


def test_a_backend_works_here():
    assert gl.gl_backend() in ("egl", "osmesa")
    assert os.environ["MUJOCO_GL"] == gl.gl_backend()


def test_probe_rejects_a_bogus_backend():
    works, diagnostic = gl.probe("nonsense")
    assert not works and "MUJOCO_GL" in diagnostic


def test_user_value_wins_without_probing(fresh):
    fresh.setenv("MUJOCO_GL", "osmesa")
    fresh.setattr(gl, "probe", lambda backend: pytest.fail("must not probe"))
    assert gl.ensure_gl_backend() == "osmesa"
    assert os.environ["PYOPENGL_PLATFORM"] == "osmesa"


def test_empty_value_counts_as_unset_and_falls_back_to_osmesa(fresh):
    fresh.setenv("MUJOCO_GL", "")
    tried = []

    def probe(backend):
        tried.append(backend)
        return backend == "osmesa", "no EGL display"

    fresh.setattr(gl, "probe", probe)
    assert gl.ensure_gl_backend() == "osmesa" and tried == ["egl", "osmesa"]
    assert os.environ["MUJOCO_GL"] == os.environ["PYOPENGL_PLATFORM"] == "osmesa"


def test_no_backend_names_the_debian_packages(fresh):
    fresh.setattr(gl, "probe", lambda backend: (False, f"{backend} broken"))
    with pytest.raises(GLBackendError, match="libegl1 libgl1-mesa-dri libosmesa6") as error:
        gl.ensure_gl_backend()
    assert "egl: egl broken" in str(error.value) and "osmesa: osmesa broken" in str(error.value)


def test_make_env_needs_no_exported_variable():
    """A fresh process without MUJOCO_GL renders, even if dm_control was imported first."""
    code = ("import dm_control.suite, os; from seex.envs import make_env; "
            "env = make_env('walker_stand', distractors='none', render='fast'); "
            "obs, _ = env.reset(seed=0); env.close(); "
            "print(os.environ['MUJOCO_GL'], int(obs['image'].std() > 10))")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() in (["egl", "1"], ["osmesa", "1"])
