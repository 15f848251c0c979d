"""dm_control back-ends of the URLB tasks behind one small interface.

:class:`Simulation` wraps a dm_control ``control.Environment`` (walker, quadruped) or a
``composer.Environment`` (jaco) and exposes what the pixel env needs: reseedable reset, a
step in normalised actions, the physics, and a flat proprioceptive state. :data:`DOMAINS`
holds the per-domain rendering facts (camera, which geoms the video replaces). dm_control is
imported only when a simulation is built, after the GL backend has been chosen.
"""

from dataclasses import dataclass

import numpy as np

from seex.envs.gl import ensure_gl_backend


@dataclass(frozen=True)
class Domain:
    """Rendering facts of a domain.

    Attributes:
        camera: camera id or name (walker 0, quadruped 2, jaco ``front_close``).
        background_geoms: geoms replaced by the video together with the sky (quadruped: its
            floor, which fills the view; jaco: the arena's ground plane, else the video would
            only show in a thin strip of sky; walker: none, it keeps its floor).
    """

    camera: int | str
    background_geoms: tuple[str, ...]


DOMAINS = {
    "walker": Domain(camera=0, background_geoms=()),
    "quadruped": Domain(camera=2, background_geoms=("floor",)),
    "jaco": Domain(camera="front_close", background_geoms=("ground",)),
}


class Simulation:
    """A dm_control environment with normalised actions and explicit seeding.

    Args:
        task: a walker, quadruped or jaco task of :data:`seex.envs.TASKS`.
    """

    def __init__(self, task: str):
        ensure_gl_backend()
        self.task, self.domain = task, task.split("_", 1)[0]
        self.env = _load(task)
        spec = self.env.action_spec()
        self.low = np.asarray(spec.minimum, np.float64)
        self.high = np.asarray(spec.maximum, np.float64)
        self.action_dim = int(spec.shape[0])
        self._last = None

    @property
    def physics(self):
        """The dm_control physics (``.model.ptr`` / ``.data.ptr`` are the raw MuJoCo structs)."""
        return self.env.physics

    def _random_state(self) -> np.random.RandomState:
        if hasattr(self.env, "random_state"):  # composer
            return self.env.random_state
        return self.env.task.random

    def reset(self, seed: int) -> np.ndarray:
        """Reseed the task's random state in place and start an episode; return the state."""
        self._random_state().seed(seed)
        self._last = self.env.reset()
        return self.state()

    def step(self, action: np.ndarray) -> tuple[float, bool, bool]:
        """One control step with ``action`` in [-1, 1]^A.

        Returns:
            ``(reward, terminated, truncated)``: dm_control signals a time limit with a last
            step of discount 1 and a termination with discount 0.
        """
        scaled = self.low + (action.astype(np.float64) + 1.0) * 0.5 * (self.high - self.low)
        self._last = self.env.step(scaled)
        last = self._last.last()
        terminated = last and float(self._last.discount) == 0.0
        return float(self._last.reward or 0.0), terminated, last and not terminated

    def state(self) -> np.ndarray:
        """The task's (proprioceptive) observation, flattened: float32 (S,)."""
        values = self._last.observation.values()
        return np.concatenate([np.asarray(v, np.float32).ravel() for v in values])


def _load(task: str):
    if task.startswith("jaco_reach_"):
        from seex.envs.jaco import make_jaco

        return make_jaco(task.removeprefix("jaco_reach_"), random=0)
    from seex.envs.tasks import load_suite_task

    return load_suite_task(task, random=0)
