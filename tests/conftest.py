"""Test-wide settings and the session's shared trained model.

One intra-op thread per process: the tests' networks are tiny; with two threads per process on a
2-core machine that also runs rendering (llvmpipe), subprocesses and, under ``pytest -n 2``
(``make test``), a second test worker, torch's thread pool oversubscribes the cores and tiny ops
get tens of times slower. Subprocesses started by tests inherit the setting.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from dataclasses import dataclass  # noqa: E402
from typing import Any  # noqa: E402

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)

#: The shared separation run: SeeX's world model alone on ``toy_reach`` at the small preset, with
#: Exo-Rec ramped in over updates 100-200 instead of the preset's 200-400 (measured with
#: ``bench/separation.py --preset small --threads 1 --updates 500 --eval-every 50
#: world_model.separation_delay=100 world_model.separation_ramp=100``: the mask's IoU with the
#: two moving discs is 0.02 at update 100, 0.19 at 400, 0.48 at 450 and 0.53 at 500; this
#: fixture's own run, whose random draws differ from the benchmark's, scores 0.63 at 500).
SEPARATION_UPDATES = 500
SEPARATION_OVERRIDES = ["world_model.separation_delay=100", "world_model.separation_ramp=100"]


@dataclass
class SeparationRun:
    """A trained SeeX agent, its environment, its training data and its mask scores."""

    agent: Any
    env: Any
    data: Any
    scores: dict[str, float]


@pytest.fixture(scope="session")
def separation_run() -> SeparationRun:
    """The one trained separation model of the session (≈ 4 minutes on one idle core): 40
    random-policy episodes, ``SEPARATION_UPDATES`` world-model updates, scored on 3 fresh
    random-policy episodes. Keep the tests that use it in ``tests/test_separation.py``: under
    ``pytest -n 2 --dist loadfile`` a second file using it would train it again on the other
    worker."""
    from seex.agent import load_agent_config, make_agent
    from seex.analysis.separation import (
        EpisodeSet,
        collect_episodes,
        fit_world_model,
        separation_scores,
    )
    from seex.envs import make_env

    torch.manual_seed(0)
    env = make_env("toy_reach", distractors="driving", seed=0)
    data = EpisodeSet(collect_episodes(env, 40, seed=0), seed=0)  # as bench/separation.py
    agent = make_agent(load_agent_config("small", "seex", "toy", SEPARATION_OVERRIDES), 2)
    fit_world_model(agent, data, SEPARATION_UPDATES)
    scores = separation_scores(agent, env, episodes=3, seed=1000, policy="random")
    return SeparationRun(agent, env, data, scores)


def pytest_collection_modifyitems(config, items):
    """The file that trains ``separation_run`` first, then the other files with slow tests, then
    the rest (each group in collection order), so that under ``pytest -n 2`` the longest work
    starts at once and the short files fill the other worker."""
    trains = {item.path for item in items if "separation_run" in item.fixturenames}
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: 0 if item.path in trains else 1 if item.path in slow else 2)
