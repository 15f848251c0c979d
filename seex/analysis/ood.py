"""Generalisation to out-of-distribution distractors (paper §5.5, Fig. 6b).

A snapshot is evaluated with the actor's mean action on its task twice, under the distractor
set it was trained with and under a test set, with the *same* episode seeds (so the physics'
initial states are identical and only the videos differ). Reported per set: the returns, their
mean and std, the normalised score (mean return / expert score,
docs/architecture.md#protocol) and its standard error over episodes; and

* ``drop``: the paper's "Drop" column, the relative change ``(test - train) / train`` of the
  normalised score (Fig. 6b: SeeX 0.82 → 0.75 is ``-0.09``);
* ``difference``: the absolute change ``test - train``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from seex.envs import EXPERT_SCORES


def evaluate_under(agent: Any, env: Any, task: str, episodes: int, seed: int,
                   top_k: int = 0) -> dict[str, Any]:
    """Returns of ``episodes`` evaluation episodes and their scores.

    Returns:
        ``returns``, ``return_mean``, ``return_std``, ``normalized_score``,
        ``normalized_stderr`` (and ``normalized_top<k>`` when ``top_k > 0``).
    """
    from seex.run.loop import run_episodes, score

    returns = run_episodes(agent, env, episodes, seed=seed)
    normalized = np.asarray(returns, np.float64) / EXPERT_SCORES[task]
    stderr = float(normalized.std(ddof=1) / np.sqrt(len(returns))) if len(returns) > 1 else None
    return {"episodes": episodes, "returns": returns, **score(returns, task, top_k),
            "normalized_stderr": stderr}


def shift(train: float, test: float) -> dict[str, float | None]:
    """``drop`` (relative, the paper's) and ``difference`` (absolute) from train to test."""
    drop = (test - train) / train if train else None
    return {"drop": drop, "difference": test - train}


def distractor_shift(agent: Any, make_env: Callable[[str], Any], task: str, train: str,
                     test: str, episodes: int, seed: int, top_k: int = 0) -> dict[str, Any]:
    """Evaluate under the ``train`` and ``test`` distractor sets and compare.

    Args:
        agent: the snapshot's agent.
        make_env: builds the task's environment for a distractor set.
        task: the task (for the expert score).
        train: training distractor set.
        test: test distractor set.
        episodes: episodes per set.
        seed: seed of the episodes (the same for both sets).
        top_k: also the mean of the best ``k`` episodes, labelled ``normalized_top<k>``.
    """
    sets = {}
    for role, distractors in (("train", train), ("test", test)):
        env = make_env(distractors)
        try:
            sets[role] = {"distractors": distractors,
                          **evaluate_under(agent, env, task, episodes, seed, top_k)}
        finally:
            env.close()
    change = shift(sets["train"]["normalized_score"], sets["test"]["normalized_score"])
    return {**sets, **change, "statistic": f"normalised score = mean return over {episodes} "
                                           "episodes (actor mean) / expert score"}
