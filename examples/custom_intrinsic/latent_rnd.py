"""Latent RND: random network distillation on SeeX's endogenous state s⁺, as a seex plug-in
written outside the package.

RND (Burda et al. 2019) rewards novelty with the error of a predictor trained to match a
fixed, randomly initialised network. Here both networks read the world model's endogenous
feature ``s⁺`` instead of pixels, so the reward is blind to the distractors (they live in
``s⁻``) and differentiable in the imagined states (the actor's dynamics gradients flow
through it). The reward of an imagined transition ``h → h + 1`` is::

    r = mean_d ( g(s⁺_{h+1}) - f(s⁺_{h+1}) )²       f: random, frozen;  g: trained on replay

divided by a running mean of its magnitude (``intrinsic.normalize``). Both networks are MLPs of
``intrinsic.layers`` × ``intrinsic.units`` to ``intrinsic.outputs`` dims.

Without installing anything (the folder on the path, the class by its import string)::

    PYTHONPATH=examples/custom_intrinsic seex pretrain agent.name=latent_rnd:LatentRND ...

or, after ``pip install -e examples/custom_intrinsic`` (its entry point), ``agent.name=latent_rnd``.
"""

from __future__ import annotations

from torch import Tensor, nn

from seex.behavior.returns import StreamNorm
from seex.nets import MLP
from seex.nets.optim import Optimizer


class LatentRND(nn.Module):
    """Random target and trained predictor on ``s⁺`` (see the module docstring).

    Args:
        config: the agent config (reads ``intrinsic`` and ``optim``).
        world_model: the separated world model; ``world_model.endo`` is the ``s⁺`` branch.
        action_size: ``A`` (unused: the reward reads states only).
        scaler: the fp16 gradient scaler, or ``None``.
    """

    #: SeeX's separated world model (``False`` would give the one-branch Dreamer model).
    separated = True

    def __init__(self, config, world_model, action_size: int, scaler=None):
        super().__init__()
        settings, size = config.intrinsic, world_model.endo.feat_size
        self.target = MLP(size, settings.outputs, settings.layers, settings.units)
        self.target.requires_grad_(False)
        self.predictor = MLP(size, settings.outputs, settings.layers, settings.units)
        self.norm = StreamNorm(settings.momentum) if settings.normalize else None
        self.scale = settings.scale
        self.optimizer = Optimizer.from_config("intrinsic", self.predictor.parameters(),
                                               config.optim, config.optim.intrinsic_lr, scaler)

    def error(self, feat: Tensor) -> Tensor:
        """``mean_d (g(s) - f(s))²``: ``[..., F]`` → ``[...]`` (fp32)."""
        return (self.predictor(feat).float() - self.target(feat).float()).square().mean(-1)

    def update(self, data, output) -> dict[str, Tensor]:
        """One predictor step on the replay batch's posterior ``s⁺`` (gradient-stopped)."""
        feat = output.observed["endo"].post.feat().detach()
        return self.optimizer.step(self.error(feat).mean())

    def reward(self, imagined) -> Tensor:
        """Intrinsic reward ``[N, H]`` of the imagined transitions."""
        reward = self.error(imagined.endo.feat()[:, 1:])
        if self.norm is not None:
            reward = self.norm(reward)
        return self.scale * reward

    def optimizers(self) -> dict[str, Optimizer]:
        """``{"intrinsic": ...}``: saved in checkpoints."""
        return {"intrinsic": self.optimizer}
