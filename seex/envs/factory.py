"""The factory of every seex environment, :func:`make_env` (re-exported by :mod:`seex.envs`)."""

from seex.envs.errors import EnvConfigError
from seex.envs.registry import check_task, domain_of

RENDER_MODES = ("paper", "fast")


def options_of(config) -> dict:
    """The task options a run's config gives :func:`make_env` beyond task, distractors, seed and
    render: ``boundary`` when it is set (a config written before the option has none)."""
    boundary = config.get("boundary", "") if hasattr(config, "get") else ""
    return {"boundary": str(boundary)} if boundary else {}


def make_env(task: str, distractors="driving", seed: int = 0, render: str = "paper", **kwargs):
    """Build a seex environment.

    Args:
        task: one of :data:`TASKS`.
        distractors: ``"none"``, ``"driving"`` (training set, grayscale), ``"random"`` (OOD test
            set, colour), a path to a folder of videos / frames, or a
            :class:`~seex.envs.videos.VideoSource` object.
        seed: seed of the first episode.
        render: ``"paper"`` (stock shadows and multisampling) or ``"fast"`` (both off, same
            geometry). Ignored by the toy tasks.
        **kwargs: task-specific options (the toy tasks: ``goal``, ``episode_steps``,
            ``lookalike``, ``boundary``).

    Returns:
        A ``gymnasium.Env`` with ``obs["image"]`` uint8 (64, 64, 3) and ``info["agent_mask"]``
        bool (64, 64), ``info["state"]`` float32 (S,).

    Raises:
        EnvConfigError: unknown task, distractor set or render mode, unusable videos, or a toy
            option given to a task of another domain.
    """
    check_task(task)
    if domain_of(task) != "toy" and kwargs.get("boundary", "clip") != "clip":
        raise EnvConfigError(f"boundary={kwargs['boundary']} applies to the toy tasks only; "
                             f"leave it out for {task}")
    if domain_of(task) != "toy":
        kwargs.pop("boundary", None)
    if render not in RENDER_MODES:
        raise EnvConfigError(f"unknown render mode {render!r}; valid: {', '.join(RENDER_MODES)}")
    from seex.envs.videos import make_source

    source = make_source(distractors)
    if domain_of(task) == "toy":
        from seex.envs.toy import TOY_CLASSES

        return TOY_CLASSES[task](source=source, seed=seed, **kwargs)
    from seex.envs.distracted import make_pixel_env

    return make_pixel_env(task, source=source, seed=seed, render=render, **kwargs)
