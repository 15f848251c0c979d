"""The toy domain: ``toy_reach`` and ``toy_explore``, fast synthetic tasks in pure NumPy.

A disc-shaped agent (radius 9 px, about 6 % of the 64×64 image: as much as the walker covers)
is moved by a 2-D action (position increments of up to ``SPEED`` px per axis and step, clipped
so that the disc stays on the canvas) and is rewarded for approaching a goal ring. Beside it
moves a **look-alike**: a disc of the same size, colour and border whose path (a Lissajous
curve with random frequencies and phases) depends only on the episode seed and the step
counter, never on the actions — so a model can tell the agent apart only by what the actions
do. Behind both lies a background: a plain static colour for ``distractors="none"``, else the
frames of an injected :class:`~seex.envs.videos.VideoSource`, one per agent step.

Per-step reward: ``tolerance(distance(agent, goal), bounds=(0, GOAL_RADIUS), margin=MARGIN)``
with a linear fall-off, in [0, 1]. Episodes last ``EPISODE_STEPS`` agent steps (no action
repeat) and end with ``truncated=True``; there is no termination.

``toy_explore`` is the same scene with a body that has to travel: the disc starts in the
top-left corner (``x, y`` within ``JITTER`` px of the lowest position ``RADIUS``), moves at
most ``EXPLORE_SPEED`` = 2 px per axis and step, for the same ``EPISODE_STEPS``. Random actions
then spread about 12 px per axis in an episode (σ of a step 2/√3 px, √100 steps), so 30 random
episodes visit about a sixth of the 20 × 20 position grid, and an explorer has room to beat
them (``tests/analysis/test_coverage.py`` measures both figures).

Walls (``boundary``): ``"clip"`` (the default of both tasks) stops the disc at the edge, so an
action that pushes into the wall changes nothing (∂x′/∂a = 0 there); ``"reflect"`` mirrors
the overshoot back from the edge (x′ = 2·edge − x − a·speed), so pushing into a wall moves the
disc away from it (∂x′/∂a = −speed) and an actor trained through the dynamics keeps a gradient.

Choices: the goal is fixed at ``GOAL`` by default (like the jaco reach targets), so a world
model trained for minutes can learn the reward; ``goal="random"`` draws it per episode. The
goal ring and the look-alike are not part of ``info["agent_mask"]`` (the actions do not move
them); the look-alike's visible pixels are ``info["distractor_mask"]``. Drawing order:
background, goal, look-alike, agent (the agent is drawn on top).
"""

import gymnasium as gym
import numpy as np

from seex.envs.errors import EnvConfigError
from seex.envs.spaces import IMAGE_SIZE, action_space, check_action, observation_space

RADIUS = 9.0
BORDER = 1.6
SPEED = 4.0
#: ``toy_explore``: the largest step per axis (px) and the start's jitter from the corner (px).
EXPLORE_SPEED = 2.0
JITTER = 3.0
EPISODE_STEPS = 100
GOAL = (46.0, 18.0)
GOAL_RADIUS = 4.0
MARGIN = 40.0
BODY_COLOUR = np.array([255, 110, 20], np.uint8)
BORDER_COLOUR = np.array([20, 20, 20], np.uint8)
GOAL_COLOUR = np.array([40, 230, 80], np.uint8)
PLAIN_BACKGROUND = np.array([70, 70, 90], np.uint8)
_LOW, _HIGH = RADIUS, IMAGE_SIZE - RADIUS - 1  # discs stay whole on the canvas
#: The range of each coordinate of a disc's centre, in pixels.
POSITION_RANGE = (_LOW, _HIGH)
_YY, _XX = np.mgrid[0:IMAGE_SIZE, 0:IMAGE_SIZE].astype(np.float32) + 0.5


def tolerance(distance: float) -> float:
    """The reward for a distance in pixels: 1 inside the goal, falling linearly to 0 at MARGIN."""
    return float(np.clip(1.0 - (distance - GOAL_RADIUS) / MARGIN, 0.0, 1.0))


def scripted_action(state: np.ndarray, speed: float = SPEED) -> np.ndarray:
    """The expert: full speed straight towards the goal (defines EXPERT_SCORES of the toy
    tasks, with each task's ``speed``).

    Args:
        state: ``info["state"]``, float32 (4,): agent x, y and goal x, y in pixels / 64.
        speed: the task's largest step per axis (px).

    Returns:
        float32 (2,) action in [-1, 1].
    """
    delta = (state[2:] - state[:2]) * IMAGE_SIZE
    return np.clip(delta / speed, -1.0, 1.0).astype(np.float32)


class RandomTargets:
    """A scripted explorer: full speed towards a uniformly drawn target, and a new target once
    within 1 px of it (the upper bound of coverage ``toy_explore`` is measured against).

    Args:
        rng: draws the targets.
        speed: the task's largest step per axis (px).
    """

    def __init__(self, rng: np.random.Generator, speed: float):
        self.rng, self.speed = rng, speed
        self.target = self._draw()

    def _draw(self) -> np.ndarray:
        return self.rng.uniform(_LOW, _HIGH, 2) / IMAGE_SIZE

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """The action for ``info["state"]`` (float32 (4,)): float32 (2,) in [-1, 1]."""
        if np.abs(state[:2] - self.target).max() * IMAGE_SIZE < 1.0:
            self.target = self._draw()
        return scripted_action(np.concatenate([state[:2], self.target]), self.speed)


BOUNDARIES = ("clip", "reflect")


def move(position: np.ndarray, step: np.ndarray, boundary: str) -> np.ndarray:
    """``position + step`` (px) kept within :data:`POSITION_RANGE` by the walls: clipped, or
    reflected from the edge (a step is shorter than the range, so one reflection suffices)."""
    moved = position + step
    if boundary == "reflect":
        moved = np.where(moved < _LOW, 2 * _LOW - moved, moved)
        moved = np.where(moved > _HIGH, 2 * _HIGH - moved, moved)
    return np.clip(moved, _LOW, _HIGH)


class Lissajous:
    """The look-alike's path: a function of its parameters and the step counter only."""

    def __init__(self, rng: np.random.Generator):
        amplitude = _HIGH - IMAGE_SIZE / 2
        self.amplitude = rng.uniform(0.5, 1.0, 2) * amplitude
        self.frequency = rng.uniform(1 / 70, 1 / 30, 2) * rng.choice([-1, 1], 2)
        self.phase = rng.uniform(0, 2 * np.pi, 2)

    def position(self, step: int) -> np.ndarray:
        """Centre (x, y) in pixels at agent step ``step``."""
        angle = 2 * np.pi * self.frequency * step + self.phase
        return IMAGE_SIZE / 2 + self.amplitude * np.sin(angle)


class RandomWalk:
    """The ``lookalike="random"`` path: moved like the agent under a uniform random policy —
    ``speed`` × U[-1, 1]² px per step, clipped to the canvas — by its own generator, never by
    the actions. Under the random policy the two discs then have the same motion statistics and
    only the actions tell them apart; unlike a Lissajous curve, the path cannot be predicted
    from its past."""

    def __init__(self, rng: np.random.Generator, steps: int, speed: float = SPEED):
        position = rng.uniform(_LOW, _HIGH, 2)
        path = [position]
        for step in rng.uniform(-1.0, 1.0, (steps, 2)):
            position = np.clip(position + speed * step, _LOW, _HIGH)
            path.append(position)
        self.path = np.stack(path)

    def position(self, step: int) -> np.ndarray:
        """Centre (x, y) in pixels at agent step ``step``."""
        return self.path[step]


LOOKALIKES = ("lissajous", "random")


def disc(centre: np.ndarray, radius: float) -> np.ndarray:
    """Boolean (64, 64) image of the pixels whose centres lie within ``radius`` of ``centre``."""
    return (_XX - centre[0]) ** 2 + (_YY - centre[1]) ** 2 <= radius**2


def ring(centre: np.ndarray, radius: float, width: float) -> np.ndarray:
    """Boolean (64, 64) annulus of outer radius ``radius`` and the given width."""
    return disc(centre, radius) & ~disc(centre, radius - width)


def draw_disc(image: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Draw an agent-looking disc (body + dark border) in place; return its (64, 64) mask.

    The centre is snapped to the nearest pixel centre, so every disc is the same pixel
    pattern (the look-alike is an exact translated copy of the agent).
    """
    centre = np.floor(centre) + 0.5
    mask = disc(centre, RADIUS)
    image[mask] = BORDER_COLOUR
    image[disc(centre, RADIUS - BORDER)] = BODY_COLOUR
    return mask


class ToyReach(gym.Env):
    """The ``toy_reach`` task (see the module docstring).

    Class attributes (what ``toy_explore`` changes): ``START`` (``"uniform"``: anywhere;
    ``"corner"``: within ``JITTER`` px of the top-left corner) and ``SPEED`` (px per axis and
    step at ``|a| = 1``).

    Args:
        source: a :class:`~seex.envs.videos.VideoSource` for the background, or ``None`` for a
            plain static background.
        seed: seed of the first episode (later episodes continue the generator).
        goal: ``"fixed"`` (at GOAL) or ``"random"`` (drawn per episode).
        episode_steps: agent steps per episode.
        lookalike: the look-alike's path: ``"lissajous"`` (smooth, predictable from its past)
            or ``"random"`` (a random walk like the agent's under a random policy).
        boundary: the walls: ``"clip"`` or ``"reflect"`` (module docstring).
    """

    #: No simulated time: 10 frames per second shows an episode of 100 steps in 10 s.
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    START = "uniform"
    SPEED = SPEED

    def __init__(self, source=None, seed: int = 0, goal: str = "fixed",
                 episode_steps: int = EPISODE_STEPS, lookalike: str = "lissajous",
                 boundary: str = "clip"):
        if boundary not in BOUNDARIES:
            raise EnvConfigError(f"unknown boundary {boundary!r}; valid: "
                                 f"{', '.join(map(repr, BOUNDARIES))}")
        self.boundary = boundary
        if goal not in ("fixed", "random"):
            raise EnvConfigError(f"unknown goal mode {goal!r}; valid: 'fixed', 'random'")
        if lookalike not in LOOKALIKES:
            raise EnvConfigError(f"unknown look-alike path {lookalike!r}; valid: "
                                 f"{', '.join(map(repr, LOOKALIKES))}")
        self.lookalike = lookalike
        self.source, self.goal_mode, self.episode_steps = source, goal, int(episode_steps)
        self.action_space = action_space(2)
        self.observation_space = observation_space()
        super().reset(seed=seed)  # gymnasium's machinery: seeds self.np_random
        self._step, self._agent, self._goal = 0, np.zeros(2), np.array(GOAL)
        self._path, self._stream, self._image = None, None, None
        self.render_mode = "rgb_array"

    def reset(self, *, seed=None, options=None):
        """Start an episode; ``seed`` re-seeds everything (same seed → same pixels).

        Returns:
            ``({"image": uint8 (64, 64, 3)}, info)``.
        """
        super().reset(seed=seed)  # re-seeds self.np_random when a seed is given
        episode_seed = int(self.np_random.integers(2**31))
        agent_rng, path_rng, goal_rng, video_rng = (
            np.random.default_rng(s) for s in np.random.SeedSequence(episode_seed).spawn(4))
        self._agent = (agent_rng.uniform(_LOW, _HIGH, 2) if self.START == "uniform"
                       else _LOW + agent_rng.uniform(0.0, JITTER, 2))
        self._path = (Lissajous(path_rng) if self.lookalike == "lissajous"
                      else RandomWalk(path_rng, self.episode_steps, self.SPEED))
        if self.goal_mode == "random":
            self._goal = goal_rng.uniform(_LOW, _HIGH, 2)
        if self.source is not None:
            self._stream = self.source.stream(int(video_rng.integers(2**31)))
        self._step = 0
        return self._observe()

    def step(self, action):
        """Move the agent by ``SPEED * action`` px (the walls: ``boundary``) and render.

        Args:
            action: float32 (2,) in [-1, 1] (x, y).

        Returns:
            ``(obs, reward, terminated, truncated, info)``; reward in [0, 1].
        """
        action = check_action(action, self.action_space)
        self._agent = move(self._agent, self.SPEED * action, self.boundary)
        self._step += 1
        obs, info = self._observe()
        reward = tolerance(float(np.linalg.norm(self._agent - self._goal)))
        return obs, reward, False, self._step >= self.episode_steps, info

    def _background(self) -> np.ndarray:
        if self._stream is None:
            return np.broadcast_to(PLAIN_BACKGROUND, (IMAGE_SIZE, IMAGE_SIZE, 3)).copy()
        return self._stream.frame(self._step).copy()

    def _observe(self):
        image = self._background()
        image[ring(self._goal, GOAL_RADIUS + 1.5, 2.0)] = GOAL_COLOUR
        lookalike = self._path.position(self._step)
        distractor = draw_disc(image, lookalike)
        agent = draw_disc(image, self._agent)
        self._image = image
        state = np.concatenate([self._agent, self._goal]) / IMAGE_SIZE
        info = {
            "agent_mask": agent,
            "distractor_mask": distractor & ~agent,
            "state": state.astype(np.float32),
            "distractor_state": (lookalike / IMAGE_SIZE).astype(np.float32),
        }
        return {"image": image}, info

    def render(self):
        """The last observation image, uint8 (64, 64, 3) (None before the first reset)."""
        return self._image

class ToyExplore(ToyReach):
    """The ``toy_explore`` task: ``toy_reach``'s scene, the disc starting in the top-left
    corner and moving at most ``EXPLORE_SPEED`` px per step (module docstring)."""

    START = "corner"
    SPEED = EXPLORE_SPEED


#: The class of each toy task.
TOY_CLASSES = {"toy_reach": ToyReach, "toy_explore": ToyExplore}
