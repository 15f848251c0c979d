"""The task table: names, domains, expert scores and how each domain steps. Imports nothing
heavy."""

from typing import NamedTuple

from seex.envs.errors import UnknownTaskError

WALKER_TASKS = ("walker_stand", "walker_walk", "walker_run", "walker_flip")
QUADRUPED_TASKS = ("quadruped_stand", "quadruped_walk", "quadruped_run", "quadruped_jump")
JACO_TASKS = (
    "jaco_reach_top_left",
    "jaco_reach_top_right",
    "jaco_reach_bottom_left",
    "jaco_reach_bottom_right",
)
URLB_TASKS = WALKER_TASKS + QUADRUPED_TASKS + JACO_TASKS
TOY_TASKS = ("toy_reach", "toy_explore")
TASKS = URLB_TASKS + TOY_TASKS

#: Expert returns used for normalisation (score = return / expert). The 12 URLB numbers come
#: from the URLB authors; each toy task's is the mean return of the scripted controller
#: :func:`seex.envs.toy.scripted_action` (heads straight for the goal at full speed, the task's
#: speed) over 200 seeded episodes, recomputed by ``tests/envs/test_toy.py``.
EXPERT_SCORES = {
    "walker_stand": 984.0,
    "walker_walk": 971.0,
    "walker_run": 796.0,
    "walker_flip": 799.0,
    "quadruped_walk": 866.0,
    "quadruped_run": 888.0,
    "quadruped_stand": 920.0,
    "quadruped_jump": 888.0,
    "jaco_reach_top_left": 191.0,
    "jaco_reach_top_right": 223.0,
    "jaco_reach_bottom_left": 193.0,
    "jaco_reach_bottom_right": 203.0,
    "toy_reach": 98.9,
    "toy_explore": 94.2,
}

#: The task each domain's reward-free pre-training runs in (URLB's "primal" tasks).
PRIMAL_TASKS = {
    "walker": "walker_stand",
    "quadruped": "quadruped_walk",
    "jaco": "jaco_reach_top_left",
    "toy": "toy_reach",
}


class Stepping(NamedTuple):
    """How a domain's episodes go, known without building an environment (a run sizes its
    replay from it before the first frame; ``tests/envs`` checks it against the built ones).

    Attributes:
        action_dim: ``A``.
        action_repeat: frames (control steps) per agent step.
        episode_steps: agent steps per episode: the time limit (no task ends an episode
            earlier).
    """

    action_dim: int
    action_repeat: int
    episode_steps: int


#: Per domain: URLB's 1000 control steps (walker, quadruped) and 10 s = 250 control steps
#: (jaco) at action repeat 2; ``toy_reach``'s 100 steps without repeat.
STEPPING = {
    "walker": Stepping(action_dim=6, action_repeat=2, episode_steps=500),
    "quadruped": Stepping(action_dim=12, action_repeat=2, episode_steps=500),
    "jaco": Stepping(action_dim=9, action_repeat=2, episode_steps=125),
    "toy": Stepping(action_dim=2, action_repeat=1, episode_steps=100),
}


def check_task(task: str) -> str:
    """Return ``task`` if it is known, else raise :class:`UnknownTaskError` listing TASKS."""
    if task not in TASKS:
        raise UnknownTaskError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    return task


def domain_of(task: str) -> str:
    """The domain of a task: ``walker``, ``quadruped``, ``jaco`` or ``toy``.

    Raises:
        UnknownTaskError: if ``task`` is not in :data:`TASKS`.
    """
    check_task(task)
    return "toy" if task in TOY_TASKS else task.split("_", 1)[0]
