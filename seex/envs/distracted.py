"""The pixel environment of the URLB tasks, with video distractors and ground-truth masks.

Each agent step repeats the action for ``ACTION_REPEAT`` control steps (rewards summed), then
renders the camera once at 64×64 — RGB and segmentation from one scene update — and, when a
video source is given, replaces the sky pixels and the domain's background geoms (quadruped's
floor, jaco's ground plane; walker keeps its floor) with the stream's current frame. The video
advances one frame per agent step from a start drawn from the episode seed and never depends
on actions or physics.

``info["agent_mask"]`` is the AGENT category of the same segmentation (every geom/site of a
body that a joint connects to the world: walker's and quadruped's bodies, jaco's arm links,
hand and its target brick, not its welded base), dilated by one pixel so that it covers the
anti-aliased edges. The agent's shadow and its reflection on walker's floor are not in the
mask (with a video, quadruped's and jaco's floors are replaced, so they vanish there).
"""

import gymnasium as gym
import numpy as np

from seex.envs.dmc import DOMAINS, Simulation
from seex.envs.render import AGENT, BACKGROUND, SKY, SceneRenderer, dilate
from seex.envs.spaces import action_space, check_action, observation_space

ACTION_REPEAT = 2


class PixelEnv(gym.Env):
    """A URLB task from pixels: ``obs["image"]`` uint8 (64, 64, 3), actions in [-1, 1]^A.

    Args:
        task: a walker, quadruped or jaco task name.
        source: a :class:`~seex.envs.videos.VideoSource`, or None for plain DMC pixels.
        seed: seed of the first episode (later episodes continue the generator).
        render: ``"paper"`` or ``"fast"`` (see :mod:`seex.envs.render`).
        action_repeat: control steps per agent step.

    Attributes:
        segmentation: uint8 (64, 64) category map of the last observation (SKY, BACKGROUND,
            AGENT, STATIC of :mod:`seex.envs.render`), for tests and analysis.
        background: the video frame composited into the last observation, or None.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, task: str, source=None, seed: int = 0, render: str = "paper",
                 action_repeat: int = ACTION_REPEAT):
        self.task, self.source, self.render_quality = task, source, render
        self.action_repeat = int(action_repeat)
        self.sim = Simulation(task)
        domain = DOMAINS[self.sim.domain]
        self._renderer = SceneRenderer(self.sim.physics.model.ptr, domain.camera,
                                       domain.background_geoms, render)
        self.action_space = action_space(self.sim.action_dim)
        self.observation_space = observation_space()
        self.render_mode = "rgb_array"
        # one rendered frame per agent step, in simulated time
        fps = 1.0 / (self.sim.env.control_timestep() * self.action_repeat)
        self.metadata = {**self.metadata, "render_fps": fps}
        super().reset(seed=seed)  # gymnasium's machinery: seeds self.np_random
        self._stream, self._step, self._image = None, 0, None
        self.segmentation, self.background = None, None

    def reset(self, *, seed=None, options=None):
        """Start an episode; ``seed`` re-seeds physics and video (same seed → same pixels).

        Returns:
            ``({"image": uint8 (64, 64, 3)}, info)``.
        """
        super().reset(seed=seed)  # re-seeds self.np_random when a seed is given
        episode_seed = int(self.np_random.integers(2**31))
        physics_seed, video_seed = np.random.SeedSequence(episode_seed).generate_state(2)
        state = self.sim.reset(int(physics_seed))
        if self.source is not None:
            self._stream = self.source.stream(int(video_seed))
        self._step = 0
        return self._observe(state)

    def step(self, action):
        """Repeat ``action`` for ``action_repeat`` control steps and render.

        Args:
            action: float32 (A,) in [-1, 1].

        Returns:
            ``(obs, reward, terminated, truncated, info)``; reward summed over the repeat.

        Raises:
            ActionError: wrong shape, non-finite or out-of-bounds action.
        """
        action = check_action(action, self.action_space)
        total, terminated, truncated = 0.0, False, False
        for _ in range(self.action_repeat):
            reward, terminated, truncated = self.sim.step(action)
            total += reward
            if terminated or truncated:
                break
        self._step += 1
        obs, info = self._observe(self.sim.state())
        return obs, total, terminated, truncated, info

    def _observe(self, state: np.ndarray):
        rgb, category = self._renderer.render(self.sim.physics.data.ptr)
        self.segmentation, self.background = category, None
        if self._stream is not None:
            self.background = self._stream.frame(self._step)
            replace = (category == SKY) | (category == BACKGROUND)
            rgb = np.where(replace[..., None], self.background, rgb)
        self._image = rgb
        info = {"agent_mask": dilate(category == AGENT), "state": state}
        return {"image": rgb}, info

    def render(self):
        """The last observation image, uint8 (64, 64, 3)."""
        return self._image

    def close(self):
        """Free the renderer's GL context."""
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None


def make_pixel_env(task: str, source=None, seed: int = 0, render: str = "paper", **kwargs):
    """Build a :class:`PixelEnv` (see :func:`seex.envs.make_env` for the arguments)."""
    return PixelEnv(task, source=source, seed=seed, render=render, **kwargs)
