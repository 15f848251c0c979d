"""Intrinsic rewards, one short file per method, and their registry.

An intrinsic reward is an ``nn.Module`` built as ``INTRINSIC[name](config, world_model,
action_size, scaler)`` that implements::

    update(data: Batch, output: WorldModelOutput) -> dict[str, Tensor]   # train on replay
    reward(imagined: Imagined) -> Tensor [N, H]                        # label imagination
    optimizers() -> dict[str, Optimizer]                                # for checkpoints

The keys of :data:`INTRINSIC` are agent names; a new baseline adds one file and one line here.
Skill methods (``skill_kind`` set: DIAYN, APS) take the skills as an extra argument of
``update`` and ``reward`` and add ``choose_skill`` (see :mod:`seex.intrinsic.skills`).
Agents in :data:`SEPARATED` use SeeX's separated world model, all others the one-branch one.
"""

from seex.intrinsic.aps import APS
from seex.intrinsic.apt import APT
from seex.intrinsic.diayn import DIAYN
from seex.intrinsic.disagreement import Disagreement, disagreement
from seex.intrinsic.icm import ICM
from seex.intrinsic.lbs import LBS
from seex.intrinsic.rnd import RND

INTRINSIC = {
    "seex": Disagreement,
    "plan2explore": Disagreement,
    "icm": ICM,
    "rnd": RND,
    "lbs": LBS,
    "apt": APT,
    "diayn": DIAYN,
    "aps": APS,
}
SEPARATED = ("seex",)

__all__ = ["APS", "APT", "DIAYN", "ICM", "INTRINSIC", "LBS", "RND", "SEPARATED", "Disagreement",
           "disagreement"]
