"""Exceptions raised by the environment layer.

Every error a user can cause (a typo in a task name, an empty video folder, an action of the
wrong shape) is an :class:`EnvConfigError`, a :class:`ValueError` whose message names the
problem and the valid choices, so the CLI can catch one class and print one line.
"""

from seex.errors import SeexError


class EnvConfigError(SeexError, ValueError):
    """Bad input to the environment layer (task, distractors, videos, actions)."""


class UnknownTaskError(EnvConfigError):
    """The task name is not one of :data:`seex.envs.TASKS`."""


class UnknownDistractorsError(EnvConfigError):
    """The distractor set is neither a known name nor an existing path."""


class VideoSourceError(EnvConfigError):
    """A video folder is missing, empty or unreadable, or a video has no decodable frame."""


class ActionError(EnvConfigError):
    """An action has the wrong shape, is not finite, or lies outside the action bounds."""


class GLBackendError(SeexError, RuntimeError):
    """No headless OpenGL backend (EGL or OSMesa) works on this machine."""
