"""The factory of every seex environment, :func:`make_env` (re-exported by :mod:`seex.envs`)."""

from seex.envs.errors import EnvConfigError
from seex.envs.registry import check_task, domain_of

RENDER_MODES = ("paper", "fast")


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
