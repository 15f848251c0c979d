"""The 12 URLB pixel tasks: API, rewards, time limits, masks, compositing, seeding."""

import mujoco
import numpy as np
import pytest
from dm_control.utils import rewards

from seex.envs import ActionError, make_env
from seex.envs.jaco import TARGETS
from seex.envs.registry import STEPPING, URLB_TASKS
from seex.envs.render import AGENT, BACKGROUND, SKY, STATIC, dilate
from seex.envs.videos import VideoSource

URLB = list(URLB_TASKS)


def actions(env, count, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (count,) + env.action_space.shape).astype(np.float32)


def rollout(env, action_sequence, seed):
    obs, info = env.reset(seed=seed)
    images, masks, rewards_ = [obs["image"]], [info["agent_mask"]], []
    for action in action_sequence:
        obs, reward, _, _, info = env.step(action)
        images.append(obs["image"])
        masks.append(info["agent_mask"])
        rewards_.append(reward)
    return np.stack(images), np.stack(masks), np.array(rewards_)


@pytest.fixture(scope="module")
def quadruped_driving():
    env = make_env("quadruped_walk", distractors="driving", seed=0, render="fast")
    yield env
    env.close()


@pytest.mark.parametrize("task", URLB)
def test_task_builds_resets_and_steps(task):
    env = make_env(task, distractors="none", seed=0, render="fast")
    domain = task.split("_")[0]
    assert env.action_space.shape == (STEPPING[domain].action_dim,)
    assert env.unwrapped.action_repeat == STEPPING[domain].action_repeat
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, info = env.reset(seed=0)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float) and 0.0 <= reward <= 2.0  # two repeats of [0, 1]
        assert not terminated and not truncated
    assert obs["image"].dtype == np.uint8 and obs["image"].shape == (64, 64, 3)
    assert env.observation_space.contains(obs)
    assert info["agent_mask"].dtype == np.bool_ and info["agent_mask"].shape == (64, 64)
    assert 0.01 < info["agent_mask"].mean() < 0.5
    assert info["state"].dtype == np.float32 and info["state"].ndim == 1
    if domain == "jaco":  # the brick lies at the task's fixed position
        brick = env.sim.physics.named.data.xpos["duplo2x4/"]
        assert np.allclose(brick[:2], TARGETS[task.removeprefix("jaco_reach_")], atol=0.01)
    env.close()


@pytest.mark.parametrize("task", ["walker_stand", "quadruped_walk", "jaco_reach_top_left"])
def test_time_limit_truncates(task):
    """1000 frames (DMC) or 10 s = 250 frames (jaco) at action repeat 2: the episode length
    a run sizes its replay with (``STEPPING``)."""
    env = make_env(task, distractors="none", seed=0, render="fast")
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, np.float32)
    steps = STEPPING[task.split("_")[0]].episode_steps
    flags = [env.step(zero)[2:4] for _ in range(steps)]
    assert flags[-1] == (False, True) and not any(any(f) for f in flags[:-1])
    env.close()


def test_action_repeat_sums_rewards():
    env = make_env("walker_stand", distractors="none", seed=0, render="fast")
    env.reset(seed=0)
    reward = env.step(np.zeros(6, np.float32))[1]
    assert 1.0 < reward <= 2.0  # the walker starts standing: about 1 per frame, two frames
    env.close()


def _physics_step(task):
    env = make_env(task, distractors="none", seed=0, render="fast")
    env.reset(seed=1)
    env.sim.step(np.ones(env.action_space.shape, np.float32) * 0.3)
    return env, env.sim.physics


def test_walker_flip_reward_formula():
    env, physics = _physics_step("walker_flip")
    standing = rewards.tolerance(physics.torso_height(), bounds=(1.2, float("inf")), margin=0.6)
    stand = (3 * standing + (1 + physics.torso_upright()) / 2) / 4
    spin = physics.named.data.subtree_angmom["torso"][1]
    move = rewards.tolerance(spin, bounds=(5, float("inf")), margin=5, value_at_margin=0,
                             sigmoid="linear")
    expected = stand * (5 * move + 1) / 6
    assert env.sim.env.task.get_reward(physics) == pytest.approx(expected)
    for speed, factor in [(30.0, 1.0), (-30.0, 1 / 6)]:  # forward spin saturates; backward: 1/6
        physics.named.data.qvel["rooty"] = speed
        physics.forward()
        standing = rewards.tolerance(physics.torso_height(), bounds=(1.2, float("inf")),
                                     margin=0.6)
        stand = (3 * standing + (1 + physics.torso_upright()) / 2) / 4
        assert abs(physics.named.data.subtree_angmom["torso"][1]) > 5
        assert env.sim.env.task.get_reward(physics) == pytest.approx(stand * factor)
    env.close()


def test_quadruped_stand_and_jump_rewards():
    env, physics = _physics_step("quadruped_stand")
    upright = rewards.tolerance(physics.torso_upright(), bounds=(1, float("inf")),
                                sigmoid="linear", margin=2, value_at_margin=0)
    assert env.sim.env.task.get_reward(physics) == pytest.approx(upright)
    env.close()
    env, physics = _physics_step("quadruped_jump")
    height = physics.named.data.subtree_com["torso"][2]
    lift = rewards.tolerance(height, bounds=(1, float("inf")), margin=1, value_at_margin=0.5,
                             sigmoid="linear")
    upright = rewards.tolerance(physics.torso_upright(), bounds=(1, float("inf")),
                                sigmoid="linear", margin=2, value_at_margin=0)
    assert height < 1.0 and lift < 1.0
    assert env.sim.env.task.get_reward(physics) == pytest.approx(upright * lift)
    env.close()


def test_jaco_reward_is_tolerance_of_tcp_to_brick_site():
    env, physics = _physics_step("jaco_reach_bottom_right")
    tcp = physics.named.data.site_xpos["jaco_arm/jaco_hand/pinchsite"]
    brick = physics.named.data.site_xpos["duplo2x4/target_site"]
    expected = rewards.tolerance(np.linalg.norm(tcp - brick), bounds=(0, 0.05), margin=0.05)
    assert env.sim.env.task.get_reward(physics) == pytest.approx(expected)
    env.close()


def test_quadruped_exogeneity(quadruped_driving):
    """Same seed, different actions → identical pixels outside both agent masks."""
    env = quadruped_driving
    first = actions(env, 12, seed=0)
    images_a, masks_a, _ = rollout(env, first, seed=3)
    images_b, masks_b, _ = rollout(env, -first, seed=3)
    outside = ~(masks_a | masks_b)
    assert outside.mean() > 0.8
    assert np.array_equal(images_a[outside], images_b[outside])
    assert not np.array_equal(masks_a[-1], masks_b[-1])  # the actions moved the robot


def test_quadruped_non_agent_pixels_are_all_video(quadruped_driving):
    env = quadruped_driving
    obs, info = env.reset(seed=0)
    for action in actions(env, 3, seed=1):
        obs, _, _, _, info = env.step(action)
        outside = ~info["agent_mask"]
        assert np.array_equal(obs["image"][outside], env.background[outside])
        assert not np.any(env.segmentation == STATIC)  # floor removed: nothing else to see
        assert np.all(obs["image"][outside].std(axis=-1) == 0)  # grayscale video


def test_walker_keeps_its_floor_and_shows_video_in_the_sky():
    plain = make_env("walker_walk", distractors="none", seed=0, render="fast")
    video = make_env("walker_walk", distractors="driving", seed=0, render="fast")
    sequence = actions(plain, 4, seed=2)
    images_plain, _, _ = rollout(plain, sequence, seed=5)
    images_video, _, _ = rollout(video, sequence, seed=5)
    sky = video.segmentation == SKY
    floor = video.segmentation == STATIC
    assert sky.mean() > 0.2 and floor.mean() > 0.2 and not np.any(video.segmentation == BACKGROUND)
    assert np.array_equal(images_video[-1][floor], images_plain[-1][floor])
    assert np.array_equal(images_video[-1][sky], video.background[sky])
    assert not np.array_equal(images_video[-1][sky], images_plain[-1][sky])
    plain.close()
    video.close()


def test_video_advances_one_frame_per_agent_step():
    frames = np.zeros((10, 64, 64, 3), np.uint8)
    frames[:] = np.arange(10, dtype=np.uint8)[:, None, None, None] * 20
    env = make_env("quadruped_walk", distractors=VideoSource("ramp", frames), seed=0,
                   render="fast")
    env.reset(seed=0)
    start = int(env.background[0, 0, 0]) // 20
    for step in range(1, 13):
        env.step(np.zeros(12, np.float32))
        assert int(env.background[0, 0, 0]) // 20 == (start + step) % 10
    env.close()


def test_jaco_video_replaces_ground_and_mask_has_brick_not_base():
    env = make_env("jaco_reach_top_left", distractors="random", seed=0, render="fast")
    obs, info = env.reset(seed=0)
    model = env.sim.physics.model.ptr
    tables = env._renderer._tables
    geom = tables[int(mujoco.mjtObj.mjOBJ_GEOM)]
    assert geom[model.geom("ground").id] == BACKGROUND
    assert geom[model.geom("jaco_arm/base").id] == STATIC
    assert geom[model.geom("duplo2x4/wall_x0").id] == AGENT
    assert geom[model.geom("jaco_arm/jaco_hand/finger_tip_1").id] == AGENT
    replaced = (env.segmentation == SKY) | (env.segmentation == BACKGROUND)
    assert replaced.mean() > 0.5
    assert np.array_equal(obs["image"][replaced], env.background[replaced])
    env.close()


def test_site_and_geom_sharing_an_id_are_told_apart():
    """Quadruped: site 0 lies on the moving torso while geom 0 is the (removed) floor."""
    env = make_env("quadruped_walk", distractors="none", seed=0, render="fast")
    model = env.sim.physics.model.ptr
    assert model.geom(0).name == "floor" and model.body_weldid[model.site_bodyid[0]] != 0
    segmentation = np.zeros((1, 2, 2), np.int32)
    segmentation[0, 0] = (0, int(mujoco.mjtObj.mjOBJ_GEOM))
    segmentation[0, 1] = (0, int(mujoco.mjtObj.mjOBJ_SITE))
    ids, types = segmentation[..., 0], segmentation[..., 1]
    assert env._renderer.classify(ids, types).tolist() == [[BACKGROUND, AGENT]]
    env.close()


def test_walker_mask_covers_every_pixel_the_agent_changes():
    """Paper render with and without the walker's geoms: every changed pixel is in the mask.

    Shadows and floor reflections are switched off for this comparison: they are not part of
    the mask by design (see seex.envs.distracted).
    """
    env = make_env("walker_walk", distractors="none", seed=0, render="paper")
    model, renderer = env.sim.physics.model.ptr, env._renderer
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
        renderer.scene.flags[flag] = False
    agent_geoms = np.flatnonzero(model.body_weldid[model.geom_bodyid] != 0)
    groups = model.geom_group.copy()
    changed_total, raw_missed = 0, 0
    env.reset(seed=2)
    for action in actions(env, 9, seed=4):
        obs, _, _, _, info = env.step(action)
        model.geom_group[agent_geoms] = 5  # group 5 is not rendered
        empty, _ = env._renderer.render(env.sim.physics.data.ptr)
        model.geom_group[:] = groups
        changed = np.any(obs["image"] != empty, axis=-1)
        assert not np.any(changed & ~info["agent_mask"])
        changed_total += changed.sum()
        raw_missed += (changed & ~(env.segmentation == AGENT)).sum()
    assert changed_total > 1000 and raw_missed > 0  # the dilation is needed
    env.close()


def test_fast_render_has_same_geometry():
    paper = make_env("walker_run", distractors="none", seed=0, render="paper")
    fast = make_env("walker_run", distractors="none", seed=0, render="fast")
    image_paper, _ = paper.reset(seed=1)
    image_fast, _ = fast.reset(seed=1)
    assert np.array_equal(paper.segmentation, fast.segmentation)
    assert not np.array_equal(image_paper["image"], image_fast["image"])
    paper.close()
    fast.close()


def test_seeding_is_deterministic():
    env = make_env("walker_walk", distractors="driving", seed=0, render="fast")
    sequence = actions(env, 5, seed=0)
    a = rollout(env, sequence, seed=11)
    b = rollout(env, sequence, seed=11)
    c = rollout(env, sequence, seed=12)
    other = make_env("walker_walk", distractors="driving", seed=11, render="fast")
    first, _ = other.reset()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0][0], c[0][0])
    assert np.array_equal(first["image"], a[0][0])  # make_env(seed=s).reset() == reset(seed=s)
    env.close()
    other.close()


@pytest.mark.parametrize("action, problem", [
    (np.zeros(5), r"shape \(5,\)"),
    (np.full(6, 1.5), "out of bounds"),
    (np.full(6, np.nan), "non-finite"),
    ("left", "not numeric"),
])
def test_bad_action_raises(action, problem):
    env = make_env("walker_walk", distractors="none", seed=0, render="fast")
    env.reset(seed=0)
    with pytest.raises(ActionError, match=problem + r".*expected shape \(6,\) with values in"):
        env.step(action)
    env.close()


def test_dilate_grows_by_one_pixel():
    mask = np.zeros((5, 5), bool)
    mask[2, 2] = True
    assert dilate(mask).sum() == 5 and dilate(mask)[1, 2] and not dilate(mask)[1, 1]


def test_passes_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = make_env("quadruped_run", distractors="random", seed=0, render="fast")
    check_env(env, skip_render_check=True)
    env.close()
