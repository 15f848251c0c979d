"""seex — SeeX: unsupervised model-based RL from pixels in visually distracted environments.

Importing :mod:`seex` is cheap: MuJoCo, dm_control and the networks are imported only by the
sub-modules that need them (``seex.envs`` builds environments lazily, ``seex.agent`` pulls torch).
"""

__version__ = "0.1.0"
