"""Intrinsic rewards, one short file per method, and their registry.

An intrinsic reward is an ``nn.Module`` built as ``Plugin(config, world_model, action_size,
scaler)`` (``config``: the agent config, :class:`~seex.intrinsic.config.PluginConfig`) that
implements::

    update(data: Batch, output: WorldModelOutput) -> dict[str, Tensor]   # train on replay
    reward(imagined: Imagined) -> Tensor [N, H]                        # label imagination
    optimizers() -> dict[str, Optimizer]                                # for checkpoints

:mod:`seex.intrinsic.registry` maps agent names to the import strings of these classes (a new
built-in baseline adds one file and one line there; other packages add methods without
editing seex, see ``docs/extending.md``). Skill methods (``skill_kind`` set: DIAYN, APS) take
the skills as an extra argument of ``update`` and ``reward`` and add ``choose_skill`` (see
:mod:`seex.intrinsic.skills`). Agents in :data:`SEPARATED` use SeeX's separated world model,
all others the one-branch one.

Importing this package does not import torch; the classes are imported when first used.
"""

from seex.intrinsic.registry import INTRINSIC, SEPARATED
from seex.lazy import exports

__getattr__, __dir__ = exports(
    __name__, "seex.intrinsic.aps:APS", "seex.intrinsic.apt:APT", "seex.intrinsic.diayn:DIAYN",
    "seex.intrinsic.disagreement:Disagreement", "seex.intrinsic.icm:ICM",
    "seex.intrinsic.lbs:LBS", "seex.intrinsic.rnd:RND")

__all__ = ["APS", "APT", "DIAYN", "ICM", "INTRINSIC", "LBS", "RND", "SEPARATED",  # noqa: F822
           "Disagreement"]
