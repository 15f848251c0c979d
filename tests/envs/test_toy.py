"""toy_reach and toy_explore: API, reward, expert scores, exogeneity of background and
look-alike, seeding, toy_explore's start, speed and walls."""

import numpy as np
import pytest

from seex.envs import EXPERT_SCORES, ActionError, make_env
from seex.envs.registry import STEPPING
from seex.envs.toy import EPISODE_STEPS, ToyReach, scripted_action


def rollout(env, actions, seed=0):
    """Images, agent masks and rewards of one episode driven by ``actions``."""
    obs, info = env.reset(seed=seed)
    images, masks, rewards = [obs["image"]], [info["agent_mask"]], []
    for action in actions:
        obs, reward, _, _, info = env.step(action)
        images.append(obs["image"])
        masks.append(info["agent_mask"])
        rewards.append(reward)
    return np.stack(images), np.stack(masks), np.array(rewards)


@pytest.fixture(scope="module", params=["none", "driving"])
def env(request):
    return make_env("toy_reach", distractors=request.param, seed=0)


def test_shapes_and_types(env):
    obs, info = env.reset(seed=3)
    assert obs["image"].dtype == np.uint8 and obs["image"].shape == (64, 64, 3)
    assert info["agent_mask"].dtype == np.bool_ and info["agent_mask"].shape == (64, 64)
    assert info["distractor_mask"].dtype == np.bool_ and info["distractor_mask"].shape == (64, 64)
    assert info["state"].dtype == np.float32 and info["state"].shape == (4,)
    assert env.action_space.shape == (2,) and env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert 0.0 <= reward <= 1.0 and not terminated and not truncated


def test_agent_and_lookalike_cover_five_to_eight_percent(env):
    """Both discs are as large as the walker (5–8 % of the image) when fully visible."""
    _, info = env.reset(seed=0)
    for _ in range(30):
        _, _, _, _, info = env.step(env.action_space.sample())
        assert 0.05 <= info["agent_mask"].mean() <= 0.08
        assert not np.any(info["agent_mask"] & info["distractor_mask"])
        apart = np.linalg.norm(info["state"][:2] - info["distractor_state"]) * 64 > 20
        if apart:  # the look-alike is not occluded by the agent
            assert info["distractor_mask"].sum() == info["agent_mask"].sum()


def test_lookalike_looks_like_the_agent():
    """With no overlap, the look-alike's pixels are a translated copy of the agent's."""
    env = make_env("toy_reach", distractors="none", seed=0)
    obs, info = env.reset(seed=0)  # seed 0: the two discs are apart
    agent, lookalike = info["agent_mask"], info["distractor_mask"]
    assert agent.sum() == lookalike.sum() == 253
    shift = np.argwhere(lookalike).min(0) - np.argwhere(agent).min(0)
    assert np.array_equal(np.roll(agent, shift, axis=(0, 1)), lookalike)
    image = obs["image"]
    moved = np.roll(image, shift, axis=(0, 1))
    assert np.array_equal(moved[lookalike], image[lookalike])


def test_episode_truncates_at_limit():
    env = make_env("toy_reach", distractors="none", seed=0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(EPISODE_STEPS)]
    assert flags[-1] == (False, True) and not any(any(f) for f in flags[:-1])
    # what a run sizes its replay with: 2 action dimensions, no repeat, EPISODE_STEPS steps
    assert STEPPING["toy"] == (env.action_space.shape[0], getattr(env.unwrapped,
                                                                  "action_repeat", 1),
                               EPISODE_STEPS)


def test_actions_move_the_agent_and_are_clipped_to_canvas():
    env = make_env("toy_reach", distractors="none", seed=0)
    _, info = env.reset(seed=0)
    start = info["state"][:2].copy()
    _, _, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
    assert info["state"][0] * 64 == pytest.approx(min(start[0] * 64 + 4, 54), abs=1e-4)
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([-1.0, -1.0], np.float32))
    assert np.allclose(info["state"][:2] * 64, 9.0) and info["agent_mask"].any()


def scripted_returns(env, speed: float, episodes: int = 50) -> list[float]:
    """Returns of the scripted controller at ``speed`` on episodes seeded 0, 1, …"""
    returns = []
    for seed in range(episodes):
        _, info = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, info = env.step(
                scripted_action(info["state"], speed))
            total, done = total + reward, terminated or truncated
        returns.append(total)
    return returns


def test_expert_score_matches_scripted_controller():
    """EXPERT_SCORES['toy_reach'] is the scripted controller's mean return (50 episodes)."""
    from seex.envs.toy import SPEED

    returns = scripted_returns(ToyReach(None, seed=0), SPEED)
    assert np.mean(returns) == pytest.approx(EXPERT_SCORES["toy_reach"], abs=0.5)
    actions = np.random.default_rng(0).uniform(-1, 1, (EPISODE_STEPS, 2)).astype(np.float32)
    _, _, random_rewards = rollout(ToyReach(None, seed=0), actions)
    assert random_rewards.sum() < 0.5 * EXPERT_SCORES["toy_reach"]


def test_exogeneity_outside_agent_masks(env):
    """Same seed, different actions → identical pixels wherever neither episode shows the agent."""
    rng = np.random.default_rng(0)
    first = rng.uniform(-1, 1, (40, 2)).astype(np.float32)
    second = -first
    images_a, masks_a, _ = rollout(env, first, seed=7)
    images_b, masks_b, _ = rollout(env, second, seed=7)
    outside = ~(masks_a | masks_b)
    assert np.array_equal(images_a[outside], images_b[outside])
    assert not np.array_equal(images_a, images_b)  # the actions did change something


def test_background_moves_with_video_and_not_without():
    for distractors, moving in [("none", False), ("driving", True)]:
        env = make_env("toy_reach", distractors=distractors, seed=0)
        images, masks, _ = rollout(env, np.zeros((5, 2), np.float32), seed=1)
        corner = images[:, :4, :4]  # far from the goal; discs rarely there
        assert np.any(corner != corner[0]) == moving or masks[:, :4, :4].any()


def test_seeding_is_deterministic():
    actions = np.random.default_rng(1).uniform(-1, 1, (20, 2)).astype(np.float32)
    a = rollout(make_env("toy_reach", distractors="driving", seed=0), actions, seed=4)
    b = rollout(make_env("toy_reach", distractors="driving", seed=0), actions, seed=4)
    c = rollout(make_env("toy_reach", distractors="driving", seed=0), actions, seed=5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])
    unseeded = [make_env("toy_reach", distractors="none", seed=9).reset()[0]["image"]
                for _ in range(2)]
    assert np.array_equal(*unseeded)


@pytest.mark.parametrize("action", [np.zeros(3), np.zeros((1, 2)), np.array([1.5, 0.0]),
                                    np.array([np.nan, 0.0])])
def test_bad_action_raises(action):
    env = make_env("toy_reach", distractors="none", seed=0)
    env.reset(seed=0)
    with pytest.raises(ActionError, match=r"expected shape \(2,\) with values in \[-1, 1\]"):
        env.step(action)


def test_random_goal_mode_moves_goal():
    env = make_env("toy_reach", distractors="none", seed=0, goal="random")
    goals = {tuple(env.reset(seed=s)[1]["state"][2:]) for s in range(5)}
    assert len(goals) == 5


def test_passes_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("toy_reach", distractors="random", seed=0), skip_render_check=True)


def test_random_walk_lookalike_moves_like_the_agent_and_ignores_the_actions():
    from seex.envs.errors import EnvConfigError
    from seex.envs.toy import SPEED

    env = make_env("toy_reach", distractors="driving", seed=0, lookalike="random")
    rng = np.random.default_rng(0)
    paths = []
    for actions in (rng.uniform(-1, 1, (60, 2)), np.zeros((60, 2))):
        env.reset(seed=3)
        path = [env.step(a.astype(np.float32))[4]["distractor_state"] for a in actions]
        paths.append(np.array(path) * 64)
    np.testing.assert_array_equal(paths[0], paths[1])  # the actions never move it
    steps = np.abs(np.diff(paths[0], axis=0))
    assert steps.max() <= SPEED + 1e-4 and steps.mean() > 0.3 * SPEED  # agent-like speed
    # not a smooth curve: its increments are uncorrelated (a Lissajous path's are ≈ 1)
    moves = np.diff(paths[0], axis=0)
    lag = [np.corrcoef(moves[:-1, i], moves[1:, i])[0, 1] for i in range(2)]
    assert max(abs(c) for c in lag) < 0.4
    smooth = make_env("toy_reach", distractors="none", seed=0)
    smooth.reset(seed=3)
    curve = np.diff([smooth.step(np.zeros(2, np.float32))[4]["distractor_state"]
                     for _ in range(60)], axis=0)
    assert min(np.corrcoef(curve[:-1, i], curve[1:, i])[0, 1] for i in range(2)) > 0.9
    with pytest.raises(EnvConfigError, match="unknown look-alike path 'spiral'.*'random'"):
        make_env("toy_reach", distractors="none", seed=0, lookalike="spiral")


# ------------------------------------------------------------------------------ toy_explore
def test_toy_explore_starts_in_the_corner_and_moves_two_pixels():
    from seex.envs.toy import EXPLORE_SPEED, JITTER, RADIUS

    env = make_env("toy_explore", distractors="none", seed=0)
    starts = np.array([env.reset(seed=s)[1]["state"][:2] * 64 for s in range(20)])
    assert np.all(starts >= RADIUS) and np.all(starts <= RADIUS + JITTER)
    assert len({tuple(s) for s in starts}) == 20  # jittered
    _, info = env.reset(seed=0)
    before = info["state"][:2] * 64
    _, _, _, _, info = env.step(np.array([1.0, 0.5], np.float32))
    np.testing.assert_allclose(info["state"][:2] * 64 - before, [EXPLORE_SPEED, 1.0], atol=1e-4)
    flags = [env.step(np.zeros(2, np.float32))[3] for _ in range(EPISODE_STEPS - 1)]
    assert flags[-1] and not any(flags[:-1])


def test_toy_explore_walls_clip_by_default_and_reflect_as_an_option():
    from seex.envs.errors import EnvConfigError
    from seex.envs.toy import POSITION_RANGE

    low = POSITION_RANGE[0]
    left = np.array([-1.0, -1.0], np.float32)
    for boundary, expected in (("clip", low), ("reflect", None)):
        env = make_env("toy_explore", distractors="none", seed=0, boundary=boundary)
        _, info = env.reset(seed=0)
        path = [info["state"][:2] * 64]
        for _ in range(6):
            path.append(env.step(left)[4]["state"][:2] * 64)
        path = np.array(path)
        assert np.all(path >= low - 1e-4)
        if expected is not None:  # clipped: stuck on the wall
            np.testing.assert_allclose(path[-4:], low, atol=1e-4)
        else:  # reflected: the overshoot comes back, the disc bounces between low and low + 2
            assert np.all(path[-4:] <= low + 2 + 1e-4) and np.ptp(path[-4:, 0]) > 0.5
            # at the wall, pushing into it moves the disc away: x' = 2 low - (x - 2)
            x = path[-2, 0]
            assert path[-1, 0] == pytest.approx(2 * low - (x - 2) if x - 2 < low else x - 2,
                                                abs=1e-4)
    with pytest.raises(EnvConfigError, match="unknown boundary 'bounce'; valid: 'clip', 'reflect'"):
        make_env("toy_explore", distractors="none", seed=0, boundary="bounce")
    with pytest.raises(EnvConfigError, match="toy tasks only"):
        make_env("walker_stand", distractors="none", seed=0, boundary="reflect")


def test_toy_explore_expert_score_matches_its_scripted_controller():
    """EXPERT_SCORES['toy_explore'] is the scripted controller's mean return at 2 px/step."""
    from seex.envs.toy import EXPLORE_SPEED, ToyExplore

    returns = scripted_returns(ToyExplore(None, seed=0), EXPLORE_SPEED)
    assert np.mean(returns) == pytest.approx(EXPERT_SCORES["toy_explore"], abs=0.5)


def test_toy_explore_keeps_the_scene_of_toy_reach():
    """Same renderer: look-alike, videos, goal ring, masks and state."""
    env = make_env("toy_explore", distractors="driving", seed=0, lookalike="random")
    obs, info = env.reset(seed=1)
    assert obs["image"].shape == (64, 64, 3) and info["state"].shape == (4,)
    assert info["agent_mask"].sum() == 253 and info["distractor_mask"].any()
    from gymnasium.utils.env_checker import check_env

    check_env(make_env("toy_explore", distractors="none", seed=0), skip_render_check=True)
