"""Gymnasium IDs: ``gymnasium.make("seex/<task>-v0", distractors=..., render=...)``.

:func:`register_ids` registers one ID per task of :data:`~seex.envs.registry.TASKS` in
gymnasium's registry; ``import seex.envs`` calls it, so ``import seex.envs`` before
``gymnasium.make`` is enough. Gymnasium 1.0 dropped its plug-in entry points, and an ID with a
module prefix, ``gymnasium.make("seex.envs:seex/walker_walk-v0")``, is its way to name an
environment without importing its package first (gymnasium imports ``seex.envs``, which
registers the IDs). Registering imports gymnasium only, never MuJoCo or torch: the environment
is built by :func:`make` when ``gymnasium.make`` is called.

Each ID's keyword arguments are :func:`seex.envs.make_env`'s (``distractors``, ``render``,
``seed`` of the first episode, the task's own options); gymnasium adds ``render_mode``, of which
``None`` and ``"rgb_array"`` (the last observation) exist. Episodes end by the task's own time
limit (``truncated=True``); no ``TimeLimit`` wrapper is added.
"""

from seex.envs.errors import EnvConfigError
from seex.envs.registry import TASKS

NAMESPACE = "seex"
VERSION = 0
RENDER_MODES = (None, "rgb_array")


def env_id(task: str) -> str:
    """The gymnasium ID of a task, e.g. ``seex/walker_walk-v0``."""
    return f"{NAMESPACE}/{task}-v{VERSION}"


def make(task: str, distractors="driving", render: str = "paper", render_mode=None,
         seed: int = 0, **kwargs):
    """Build the environment of an ID: :func:`seex.envs.make_env` with gymnasium's
    ``render_mode`` (``None`` or ``"rgb_array"``).

    Raises:
        EnvConfigError: an unknown render mode, task, distractor set or render quality.
    """
    if render_mode not in RENDER_MODES:
        raise EnvConfigError(f"unknown render_mode {render_mode!r}; valid: None, 'rgb_array' "
                             "(render='paper' | 'fast' sets the render quality)")
    from seex.envs.factory import make_env

    env = make_env(task, distractors=distractors, seed=seed, render=render, **kwargs)
    env.render_mode = render_mode
    return env


def register_ids() -> None:
    """Register ``seex/<task>-v0`` for every task (once per process: known IDs are kept)."""
    import gymnasium

    for task in TASKS:
        if env_id(task) not in gymnasium.registry:
            gymnasium.register(env_id(task), entry_point=f"{__name__}:make",
                               kwargs={"task": task})
