"""Options of the optimisers (:class:`seex.nets.optim.Optimizer`), SeeX Table 2."""

from __future__ import annotations

from dataclasses import dataclass

from seex.options import opt


@dataclass
class OptimConfig:
    """Adam settings shared by all optimisers (SeeX Table 2)."""

    world_model_lr: float = opt(3e-4, "learning rate of the world model")
    actor_lr: float = opt(8e-5, "learning rate of the actor")
    critic_lr: float = opt(8e-5, "learning rate of the critic")
    intrinsic_lr: float = opt(3e-4, "learning rate of the intrinsic-reward heads")
    eps: float = opt(1e-5, "Adam epsilon")
    clip: float = opt(100.0, "gradient-norm clip")
    weight_decay: float = opt(1e-6, "weight decay: every parameter shrinks by this fraction "
                                     "at each step, before Adam's (URLB-pixels')")
    nan_loss: list[str] = opt([], "test hook: optimisers (wm, intrinsic, actor, critic) whose "
                                  "loss is made NaN from their step nan_loss_from on")
    nan_loss_from: int = opt(1, "test hook: the first step of nan_loss (1-based, counted in "
                                "the running process)")
