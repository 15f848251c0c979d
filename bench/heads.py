"""The intrinsic reward of imagined states through the frozen heads: imagination's fast path
against the plain one (a benchmark, not a test).

Plan2Explore and SeeX label the ``N·(H - 1)`` imagined transitions after the start states with
the disagreement of ``K`` frozen heads and differentiate it in the states (the actor learns
through the dynamics): ``[N, H + 1]`` states → reward ``[N, H]``, forward and backward. Times,
in fp32, the variants taking turns (``timing.interleaved_ms``):

* ``fast``: what seex runs in imagination (``Disagreement.reward`` →
  ``seex.intrinsic.disagreement.frozen_reward``: blocks of rows, the first layer gathering the
  one-hot rows, gradients in the features only, the start states without autograd);
* ``plain``: the heads in autograd ops on the whole tensor and the blocked ``disagreement``
  (seex's computation before, still the path outside imagination).

Both give the same values and gradients (checked here, and in ``tests/test_intrinsic.py``).

    python bench/heads.py --preset small --threads 1
    python bench/heads.py --preset paper --threads 2 --repeats 2 \
        --out bench/results/heads_paper_no_native_bf16.json
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import torch
from timing import interleaved_ms, machine

from seex.agent import load_agent_config, make_agent
from seex.intrinsic.disagreement import disagreement
from seex.nets.distributions import sample_one_hot
from seex.nets.optim import frozen
from seex.types import Imagined, State

ACTIONS = 6  # walker's action size


def imagined_states(agent, starts: int, horizon: int) -> tuple[Imagined, tuple]:
    """Random imagination-like states ``[starts, horizon + 1]`` (straight-through one-hot
    samples, the start gradient-stopped) and the leaves ``(deter, logits)`` they come from."""
    rssm = agent.world_model.endo.rssm
    deter = torch.randn(starts, horizon + 1, rssm.deter, requires_grad=True)
    logits = torch.randn(starts, horizon + 1, rssm.stoch, rssm.classes, requires_grad=True)
    stoch = sample_one_hot(logits, torch.rand(logits.shape))
    endo = State(deter=torch.cat([deter[:, :1].detach(), deter[:, 1:]], 1),
                 stoch=torch.cat([stoch[:, :1].detach(), stoch[:, 1:]], 1), logits=logits)
    return Imagined(endo=endo, action=torch.rand(starts, horizon, ACTIONS)), (deter, logits)


def reward(agent, imagined: Imagined, fast: bool):
    """The reward ``[N, H]`` of one variant (the heads frozen, as in behaviour learning)."""
    module = agent.intrinsic
    with frozen(module):
        if fast:
            assert module.fast(imagined)
            return module.reward(imagined)
        return disagreement(module.predict(imagined.endo.feat()[:, :-1],
                                           imagined.action.detach()))


def main(argv: list[str] | None = None) -> dict:
    """Time both variants at a preset's sizes, print and write the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="sizes of this agent preset")
    parser.add_argument("--starts", type=int, default=0, help="N (0 = the preset's B·T)")
    parser.add_argument("--repeats", type=int, default=3, help="timed passes (median)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/heads.json", help="JSON file")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    config = load_agent_config(args.preset, "plan2explore", "walker",
                               ["precision=fp32", "intrinsic.normalize=false"])
    torch.manual_seed(0)
    agent = make_agent(config, ACTIONS)  # also keeps freed memory, as in training
    starts = args.starts or config.batch_size * config.batch_length
    imagined, leaves = imagined_states(agent, starts, config.behavior.horizon)
    upstream = torch.rand(starts, config.behavior.horizon)
    results = {}
    for fast in (False, True):  # the same values and gradients
        value = reward(agent, imagined, fast)
        results[fast] = value.detach(), torch.autograd.grad((value * upstream).sum(), leaves,
                                                            retain_graph=True)
    torch.testing.assert_close(results[True][0], results[False][0], rtol=1e-4, atol=1e-7)
    for got, expected in zip(results[True][1], results[False][1], strict=True):
        # a hidden unit at its ReLU's kink may fall on the other side in one of the two (its
        # pre-activation rounded differently): a few entries then differ by that unit's share,
        # so the gradients are compared as wholes
        error = float((got - expected).norm() / expected.norm())
        assert error < 1e-4, f"gradients differ: relative error {error:.2e}"

    def both(fast: bool) -> None:
        torch.autograd.grad((reward(agent, imagined, fast) * upstream).sum(), leaves,
                            retain_graph=True)

    ms = interleaved_ms({name: functools.partial(both, name == "fast")
                         for name in ("plain", "fast")}, args.repeats)
    result = {"machine": machine(), "preset": args.preset, "starts": starts,
              "horizon": config.behavior.horizon, "heads": config.intrinsic.heads,
              "ms_forward_backward": ms, "plain_over_fast": ms["plain"] / ms["fast"]}
    print(f"{args.preset}: {starts} starts × H = {config.behavior.horizon}, "
          f"K = {config.intrinsic.heads}, {args.threads} thread(s): plain {ms['plain']:.0f} ms, "
          f"fast {ms['fast']:.0f} ms forward + backward ({result['plain_over_fast']:.2f}×)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
