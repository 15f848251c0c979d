"""seex's Plan2Explore and URLB-pixels' in lockstep: from the same weights, on the same replay
batches, with the same noise, for many updates in a row; and acting on the same observations.

``bench/parity.py`` compares one update, stage by stage, from fixed states. What it cannot see
is a difference that builds up over updates (optimiser state, the reward normaliser's running
magnitude, the target critic's schedule, the order of the stages inside ``update``), or one in
acting, which no update reads. Here both agents are built from seex's weights
(:func:`parity.load_into_reference`; the reference in ``bench/explore.py``'s wrapper, its heads
at seex's width, its reward normaliser on), the reference draws seex's noise
(:func:`parity.same_noise`) and both are seeded alike before each update. Per update it records
both agents' losses and the relative distance between their weights, per module group
(‖θ_seex − θ_ref‖ / ‖θ_ref‖). Rounding alone makes the weights drift apart slowly (Adam divides
each gradient by its running size, so gradients near zero amplify it); a difference in the
computation shows as a loss that parts company or a group whose distance jumps.

The batches come from random-action episodes of the task (the seed phase of a run). The
reference's decoder keeps its final ELU unless ``--reference-decoder identity``
(``docs/parity.md``, deliberate differences).

    python bench/lockstep.py --reference ../mastering-urlb --updates 130 \\
        --out bench/results/lockstep_toy_explore.json
    python bench/lockstep.py --table bench/results/lockstep_toy_explore.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent

#: the losses compared: (name, seex's metric, the reference's)
LOSSES = (("actor loss", "actor/loss", "ref/actor_loss"),
          ("heads loss", "intrinsic/loss", "ref/disagreement_loss"),
          ("value", "behavior/value", "ref/critic"))


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, help="a checkout of mazpie/mastering-urlb")
    parser.add_argument("--task", default="toy_explore")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--updates", type=int, default=130)
    parser.add_argument("--episodes", type=int, default=10, help="random-action episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference-decoder", choices=["elu", "identity"], default="identity")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "lockstep.json")
    parser.add_argument("--table", type=Path, metavar="JSON",
                        help="print the markdown table of a finished run and exit")
    parser.add_argument("overrides", nargs="*", help="seex agent config overrides key=value")
    args = parser.parse_args(argv)
    if args.table is None and args.reference is None:
        parser.error("--reference DIR (a checkout of mazpie/mastering-urlb) is needed")
    return args


def random_replay(task: str, episodes: int, length: int, seed: int):
    """A replay holding ``episodes`` random-action episodes of ``task`` (no distractors), in
    the training loop's layout (the first step's action is zeros)."""
    import numpy as np

    from seex.envs.factory import make_env
    from seex.replay import Replay

    env, rng = make_env(task, "none", seed=seed), np.random.default_rng(seed)
    replay = Replay(None, length=length, seed=seed)
    space = env.action_space
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        step = {"image": obs["image"], "action": np.zeros(space.shape, np.float32),
                "reward": np.float32(0.0), "is_first": True, "is_terminal": False}
        replay.add_step(step)
        done = False
        while not done:
            action = rng.uniform(space.low, space.high).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(action)
            replay.add_step({"image": obs["image"], "action": action,
                             "reward": np.float32(reward), "is_first": False,
                             "is_terminal": terminated})
            done = terminated or truncated
        replay.end_episode()
    return replay, env


def groups(state: dict) -> dict[str, Any]:
    """Parameters (reference names) flattened per module group: ``wm.encoder``, ``wm.rssm``,
    ``wm.heads``, ``actor``, ``critic``, ``_target_critic``, ``disagreement``."""
    import torch

    out: dict[str, list] = {}
    for name in sorted(state):
        parts = name.split(".")
        group = ".".join(parts[:2]) if parts[0] in ("wm", "_task_behavior") else parts[0]
        out.setdefault(group.removeprefix("_task_behavior."), []).append(
            state[name].flatten().float())
    return {g: torch.cat(v) for g, v in out.items()}


def run(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np
    import torch

    sys.path.insert(0, str(HERE))
    import explore
    import parity
    from timing import machine

    from seex.agent import load_agent_config, make_agent

    torch.set_num_threads(1)
    config = load_agent_config(args.preset, "plan2explore", "toy",
                               ["precision=fp32", *args.overrides])
    replay, env = random_replay(args.task, args.episodes, config.batch_length, args.seed)
    actions = env.action_space.shape[0]
    torch.manual_seed(args.seed)
    agent = make_agent(config, action_dim=actions, device=torch.device("cpu"))
    ref = explore.reference_agent_class()(args.reference, config, actions,
                                          args.reference_decoder)
    parity.load_into_reference(ref.ref, agent)
    parity.same_noise(parity.import_reference(parity.prepare_reference(args.reference)))

    # acting: one episode on the same observations, the same noise at each step
    obs, _ = env.reset(seed=args.seed + args.episodes)
    own = theirs = None
    acting = 0.0
    for t in range(100):
        view = {"image": obs["image"][None], "is_first": np.array([t == 0])}
        torch.manual_seed(t)
        mine, own = agent.act(view, own, "train")
        torch.manual_seed(t)
        other, theirs = ref.act(view, theirs, "train")
        acting = max(acting, float(np.abs(mine - other).max()))
        obs, _, terminated, truncated, _ = env.step(mine[0])
        if terminated or truncated:
            break

    rows = []
    for update in range(args.updates):
        batch = replay.sample(config.batch_size)
        torch.manual_seed(1000 + update)
        seex_metrics = agent.update({k: v.clone() for k, v in batch.items()})
        torch.manual_seed(1000 + update)
        ref_metrics = ref.update({k: v.clone() for k, v in batch.items()})
        mine_state, their_state = parity.reference_state(agent), ref.ref.state_dict()
        a = groups(mine_state)
        b = groups({k: their_state[k] for k in mine_state})
        rows.append({"update": update,
                     "losses": {name: [seex_metrics[s], ref_metrics[r]]
                                for name, s, r in LOSSES},
                     "distance": {g: float((a[g] - b[g]).norm() / (b[g].norm() + 1e-12))
                                  for g in a}})
        print(update, " ".join(f"{g}={d:.1e}" for g, d in rows[-1]["distance"].items()),
              flush=True)
    return {"machine": machine(), "task": args.task, "preset": args.preset,
            "overrides": args.overrides, "reference_decoder": args.reference_decoder,
            "episodes": args.episodes, "acting_max_difference": acting, "rows": rows}


def markdown(data: dict[str, Any], every: int = 10) -> str:
    """Every ``every``-th update (and the first three): both agents' losses and the groups'
    weight distances."""
    rows = data["rows"]
    names = list(rows[0]["distance"])
    head = ["update", *[f"{n} (seex / ref)" for n, _, _ in LOSSES], *names]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        if row["update"] < 3 or (row["update"] + 1) % every == 0:
            losses = [f"{s:.4g} / {r:.4g}" for s, r in row["losses"].values()]
            distance = [f"{row['distance'][n]:.1e}" for n in names]
            lines.append("| " + " | ".join([str(row["update"]), *losses, *distance]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.table is not None:
        data = json.loads(args.table.read_text())
        print(f"acting: largest action difference over one episode "
              f"{data['acting_max_difference']:.1e}")
        print(markdown(data))
        return 0
    data = run(args)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
