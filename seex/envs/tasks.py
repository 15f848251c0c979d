"""The URLB tasks that dm_control's suite lacks, built from its own models and task classes.

* ``walker_flip``: the stock walker model; reward = stand_reward × (5·move + 1) / 6 where
  stand_reward is the stock walker's standing reward and move = tolerance(torso angular
  momentum about y, bounds (5, ∞), margin 5, value_at_margin 0, linear). 25 s at 0.025 s.
* ``quadruped_stand``: reward = upright (stock quadruped's upright tolerance: torso z-axis
  projection, bounds (1, ∞), margin 2, value_at_margin 0, linear).
* ``quadruped_jump``: upright × tolerance(centre-of-mass height, bounds (1, ∞), margin 1,
  value_at_margin 0.5, linear). Both quadruped tasks: the stock walk-task model (floor of half
  size 10, walls, ball and terrain removed), 20 s at 0.02 s, random initial orientation.

dm_control is imported inside the functions only.
"""

SPIN_SPEED = 5.0
JUMP_HEIGHT = 1.0


def walker_flip(random=None):
    """The ``walker_flip`` dm_control environment (1000 control steps)."""
    from dm_control.rl import control
    from dm_control.suite import walker
    from dm_control.utils import rewards

    class Flip(walker.PlanarWalker):
        """Stand up and spin forwards: the stock stand reward scaled by a spin term."""

        def __init__(self, random=None):
            super().__init__(move_speed=0, random=random)  # move_speed 0: stand reward only

        def get_reward(self, physics):
            spin = physics.named.data.subtree_angmom["torso"][1]
            move = rewards.tolerance(spin, bounds=(SPIN_SPEED, float("inf")), margin=SPIN_SPEED,
                                     value_at_margin=0, sigmoid="linear")
            return super().get_reward(physics) * (5 * move + 1) / 6

    physics = walker.Physics.from_xml_string(*walker.get_model_and_assets())
    return control.Environment(physics, Flip(random=random),
                               time_limit=walker._DEFAULT_TIME_LIMIT,
                               control_timestep=walker._CONTROL_TIMESTEP)


def _quadruped_task_classes():
    from dm_control.suite import quadruped
    from dm_control.utils import rewards

    class Stand(quadruped.Move):
        """Stand upright: the stock upright reward alone."""

        def __init__(self, random=None):
            super().__init__(desired_speed=0, random=random)

        def get_reward(self, physics):
            return quadruped._upright_reward(physics)

    class Jump(Stand):
        """Lift the centre of mass above JUMP_HEIGHT while staying upright."""

        def get_reward(self, physics):
            height = physics.named.data.subtree_com["torso"][2]
            lift = rewards.tolerance(height, bounds=(JUMP_HEIGHT, float("inf")),
                                     margin=JUMP_HEIGHT, value_at_margin=0.5, sigmoid="linear")
            return super().get_reward(physics) * lift

    return {"stand": Stand, "jump": Jump}


def quadruped_task(name: str, random=None):
    """``quadruped_stand`` or ``quadruped_jump`` (name ``"stand"`` / ``"jump"``), 1000 steps."""
    from dm_control.rl import control
    from dm_control.suite import common, quadruped

    xml = quadruped.make_model(floor_size=quadruped._DEFAULT_TIME_LIMIT * quadruped._WALK_SPEED)
    physics = quadruped.Physics.from_xml_string(xml, common.ASSETS)
    task = _quadruped_task_classes()[name](random=random)
    return control.Environment(physics, task, time_limit=quadruped._DEFAULT_TIME_LIMIT,
                               control_timestep=quadruped._CONTROL_TIMESTEP)


def load_suite_task(task: str, random=None):
    """Any walker or quadruped task of :data:`seex.envs.TASKS` as a dm_control environment."""
    domain, name = task.split("_", 1)
    if task == "walker_flip":
        return walker_flip(random)
    if domain == "quadruped" and name in ("stand", "jump"):
        return quadruped_task(name, random)
    from dm_control import suite

    return suite.load(domain, name, task_kwargs={"random": random})
