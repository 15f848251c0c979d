"""Environments: the 12 URLB pixel tasks with video distractors, and the toy tasks
``toy_reach`` and ``toy_explore``.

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
from seex.envs.factory import RENDER_MODES, make_env, options_of
from seex.envs.gl import gl_backend
from seex.envs.gymnasium_ids import env_id, register_ids
from seex.envs.registry import EXPERT_SCORES, PRIMAL_TASKS, TASKS, check_task, domain_of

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
    "check_task",
    "domain_of",
    "env_id",
    "gl_backend",
    "make_env",
    "options_of",
]
