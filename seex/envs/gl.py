"""Headless OpenGL backend selection for MuJoCo rendering.

When ``MUJOCO_GL`` is unset or empty, :func:`ensure_gl_backend` tries EGL, then OSMesa, each in
a throw-away subprocess (a backend that crashes or hangs cannot poison this process), and sets
``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` (for dm_control and child processes). A user's
``MUJOCO_GL`` wins and is not probed. seex's renderer takes its GL context class from
:func:`gl_context_class`, so it works even if MuJoCo was imported before the choice.
"""

import os
import subprocess
import sys

from seex.envs.errors import GLBackendError

CANDIDATES = ("egl", "osmesa")
DEBIAN_PACKAGES = {"egl": "libegl1 libgl1-mesa-dri", "osmesa": "libosmesa6"}
PROBE_TIMEOUT_S = 60
_PROBE = """
import mujoco
model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
renderer = mujoco.Renderer(model, 16, 16)
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer.update_scene(data)
assert renderer.render().shape == (16, 16, 3)
renderer.close()
print("ok", flush=True)
"""
_chosen: str | None = None


def probe(backend: str) -> tuple[bool, str]:
    """Render a tiny scene with ``backend`` in a subprocess.

    Returns:
        ``(works, diagnostic)``: diagnostic is the tail of the subprocess's stderr on failure.
    """
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        result = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                                text=True, timeout=PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return False, f"timed out after {PROBE_TIMEOUT_S} s"
    works = result.returncode == 0 and result.stdout.strip().endswith("ok")
    lines = result.stderr.strip().splitlines()
    return works, "" if works or not lines else lines[-1]


def _set(backend: str, force_platform: bool) -> str:
    os.environ["MUJOCO_GL"] = backend
    if backend in CANDIDATES:
        if force_platform:
            os.environ["PYOPENGL_PLATFORM"] = backend
        else:
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def ensure_gl_backend() -> str:
    """Choose and export the backend (once per process); return its name.

    Raises:
        GLBackendError: neither EGL nor OSMesa works; the message names the Debian packages.
    """
    global _chosen
    if _chosen is not None:
        return _chosen
    user = os.environ.get("MUJOCO_GL", "").strip()
    if user:
        _chosen = _set(user.lower(), force_platform=False)
        return _chosen
    failures = []
    for backend in CANDIDATES:
        works, diagnostic = probe(backend)
        if works:
            _chosen = _set(backend, force_platform=True)
            return _chosen
        failures.append(f"{backend}: {diagnostic or 'failed'}")
    packages = " ".join(DEBIAN_PACKAGES[b] for b in CANDIDATES)
    raise GLBackendError(
        "no headless OpenGL backend works for MuJoCo (" + "; ".join(failures) + "). "
        f"Install the Debian packages: apt-get install -y {packages} "
        "(or set MUJOCO_GL to a backend that works, e.g. glfw with a display)")


def gl_backend() -> str:
    """The OpenGL backend MuJoCo renders with here (``egl``, ``osmesa`` or the user's value)."""
    return ensure_gl_backend()


def gl_context_class():
    """The ``GLContext`` class of the chosen backend, imported from MuJoCo's own modules.

    Picking the class here (rather than through ``mujoco.Renderer``, which fixes its backend
    when ``mujoco`` is first imported) keeps rendering headless even when MuJoCo or
    dm_control was imported before the backend was chosen.
    """
    backend = ensure_gl_backend()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext
