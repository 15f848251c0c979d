"""``jaco_reach_*``: dm_control.manipulation's Jaco arm and hand reaching a Duplo brick.

Composed from dm_control's own :class:`dm_control.manipulation.reach.Reach` task with the
standard manipulation arena, arm (``robots.make_arm``), hand and ``props.Duplo``; only the
workspace differs: the brick's spawn box is a single point, so the brick lies at a fixed
(x, y) per task (z = 0.001, random rotation about z, settled), while the tool centre point
starts uniformly in x, y ∈ [-0.1, 0.1], z ∈ [0.2, 0.4]. Reward: the stock
``tolerance(distance(TCP, brick), bounds=(0, 0.05), margin=0.05)`` (the brick's target site
sits at its frame origin, so this is the distance to the brick site). 10 s time limit at the
stock 0.04 s control timestep = 250 control steps. Observations for ``info["state"]`` use the
feature (non-camera) settings; pixels come from the ``front_close`` camera.
"""

TARGETS = {
    "top_left": (-0.09, 0.09),
    "top_right": (0.09, 0.09),
    "bottom_left": (-0.09, -0.09),
    "bottom_right": (0.09, -0.09),
}
BRICK_Z = 0.001
TCP_BOX = ((-0.1, -0.1, 0.2), (0.1, 0.1, 0.4))
TIME_LIMIT_S = 10.0
CAMERA = "front_close"


def make_jaco(target: str, random=None):
    """The composer environment of ``jaco_reach_<target>``.

    Args:
        target: one of :data:`TARGETS`.
        random: seed or ``numpy.random.RandomState``.
    """
    from dm_control import composer
    from dm_control.entities import props
    from dm_control.manipulation import reach
    from dm_control.manipulation.shared import arenas, constants, observations, robots, workspaces

    x, y = TARGETS[target]
    workspace = reach._ReachWorkspace(
        target_bbox=workspaces.BoundingBox(lower=(x, y, BRICK_Z), upper=(x, y, BRICK_Z)),
        tcp_bbox=workspaces.BoundingBox(*TCP_BOX),
        arm_offset=robots.ARM_OFFSET)
    settings = observations.PERFECT_FEATURES
    brick = props.Duplo(observable_options=observations.make_options(
        settings, observations.FREEPROP_OBSERVABLES))
    task = reach.Reach(arena=arenas.Standard(), arm=robots.make_arm(obs_settings=settings),
                       hand=robots.make_hand(obs_settings=settings), prop=brick,
                       obs_settings=settings, workspace=workspace,
                       control_timestep=constants.CONTROL_TIMESTEP)
    return composer.Environment(task, time_limit=TIME_LIMIT_S, random_state=random,
                                strip_singleton_obs_buffer_dim=True)
