"""Environments: the 12 URLB pixel tasks with video distractors, and ``toy_reach``.

Importing this package is cheap: MuJoCo and dm_control are imported only when a DMC or Jaco
environment is built (:func:`make_env`). It registers every task with gymnasium as
``seex/<task>-v0`` (:mod:`seex.envs.gymnasium_ids`).

Example:
    >>> from seex.envs import make_env
    >>> env = make_env("toy_reach", distractors="none", seed=0)
    >>> obs, info = env.reset(seed=0)
    >>> obs["image"].shape, info["agent_mask"].shape
    ((64, 64, 3), (64, 64))
"""

from seex.envs.errors import (
    ActionError,
    EnvConfigError,
    GLBackendError,
    UnknownDistractorsError,
    UnknownTaskError,
    VideoSourceError,
)
from seex.envs.gl import gl_backend
from seex.envs.gymnasium_ids import env_id, register_ids
from seex.envs.registry import EXPERT_SCORES, PRIMAL_TASKS, TASKS, check_task, domain_of

RENDER_MODES = ("paper", "fast")

register_ids()  # gymnasium.make("seex/<task>-v0", ...) from here on

__all__ = [
    "ActionError",
    "EXPERT_SCORES",
    "EnvConfigError",
    "GLBackendError",
    "PRIMAL_TASKS",
    "RENDER_MODES",
    "TASKS",
    "UnknownDistractorsError",
    "UnknownTaskError",
    "VideoSourceError",
    "domain_of",
    "env_id",
    "gl_backend",
    "make_env",
]


def make_env(task: str, distractors="driving", seed: int = 0, render: str = "paper", **kwargs):
    """Build a seex environment.

    Args:
        task: one of :data:`TASKS`.
        distractors: ``"none"``, ``"driving"`` (training set, grayscale), ``"random"`` (OOD test
            set, colour), a path to a folder of videos / frames, or a
            :class:`~seex.envs.videos.VideoSource` object.
        seed: seed of the first episode.
        render: ``"paper"`` (stock shadows and multisampling) or ``"fast"`` (both off, same
            geometry). Ignored by ``toy_reach``.
        **kwargs: task-specific options (``toy_reach``: ``goal``, ``episode_steps``, ``lookalike``).

    Returns:
        A ``gymnasium.Env`` with ``obs["image"]`` uint8 (64, 64, 3) and ``info["agent_mask"]``
        bool (64, 64), ``info["state"]`` float32 (S,).

    Raises:
        EnvConfigError: unknown task, distractor set or render mode, or unusable videos.
    """
    check_task(task)
    if render not in RENDER_MODES:
        raise EnvConfigError(f"unknown render mode {render!r}; valid: {', '.join(RENDER_MODES)}")
    from seex.envs.videos import make_source

    source = make_source(distractors)
    if domain_of(task) == "toy":
        from seex.envs.toy import ToyReach

        return ToyReach(source=source, seed=seed, **kwargs)
    from seex.envs.distracted import make_pixel_env

    return make_pixel_env(task, source=source, seed=seed, render=render, **kwargs)
