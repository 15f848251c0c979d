"""Does an inverse-trained, bottlenecked encoder find the agent and leave its look-alike? (a probe)

The candidate (AC-State / ACRO inside SeeX): an encoder ``e = μ(o) + σ(o) · ε`` (seex's
``ConvEncoder`` and two linear maps), trained only by a multi-step inverse loss
``½ ‖g(e_t, e_{t+k}, onehot(k)) − a_t‖²`` over windows ``k = 1 … K`` and a KL bottleneck
``KL(N(μ, σ²) ‖ N(0, I))`` per frame, weighted ``beta`` (off for the first ``warmup`` steps), or
with free nats: ``beta · max(KL, free_nats)`` per frame, so that each frame keeps ``free_nats``
nats without paying. ``shift`` shifts both frames of a pair by one random offset of up to that
many pixels (``seex.augment.random_shift``), so that the head cannot key on where the video's
pixels are. It is trained on random-action ``toy_reach`` episodes (``--episodes``) and then
judged on episodes it never saw:

* ``inverse``: g's error on held-out pairs (k = 1) with random actions, beside ``chance``
  (½ Σ Var a of those actions): below chance only if g generalises.
* ``swap``: pairs where the agent stands still (all-zero actions) and only the look-alike and
  the video move; ``swap ‖â‖`` is g's mean predicted ‖a‖ there, beside its mean ‖â‖ on the
  random pairs: a head grounded in the agent predicts 0.
* ``R² agent`` / ``R² look-alike``: ridge probes from μ(o) (fitted on the training episodes,
  scored on the held-out ones) to the agent's centre (``info["state"]``) and to the look-alike's
  (``info["distractor_state"]``, its centre; the mask centroid is biased where the agent covers
  it).
* ``zero_actions=true`` is the control: the same training with the targets set to 0, so the
  encoder is shaped by the bottleneck alone; its ``R² agent`` must stay low.

The criterion (docs/separation.md): R² agent ≥ 0.8 and R² look-alike ≤ 0.2 on held-out
episodes, swap ‖â‖ ≤ 0.2 × the random pairs' mean ‖a‖, and the zero-action control's R² agent ≤
0.1. A variant is ``NAME:key=value,...`` with the keys of :data:`TRAIN` (the same data for all
variants of one invocation)::

    python bench/grounded_probe.py --episodes 200 --variant base: \\
        --variant shift4:shift=4 --variant free8:shift=4,free_nats=8,beta=1 \\
        --out bench/results/grounded_probe.json
    python bench/grounded_probe.py --table bench/results/grounded_probe.json

Writes ``--out`` (the machine, the command, every variant's options, numbers and training curve);
each variant is appended to a file that exists, under its name (replacing one of that name).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

#: Training options of one variant and their defaults.
TRAIN = {"steps": 2500, "batch": 64, "K": 8, "dim": 32, "depth": 16, "lr": 1e-3, "beta": 0.0,
         "free_nats": 0.0, "warmup": 500, "shift": 0, "zero_actions": False, "seed": 0}
#: The criterion of docs/separation.md.
MIN_R2_AGENT, MAX_R2_LOOKALIKE, MAX_SWAP_RATIO, MAX_R2_CONTROL = 0.8, 0.2, 0.2, 0.1
#: Ridge penalty on standardised features.
RIDGE = 1.0


def parse_variant(text: str) -> tuple[str, dict]:
    """``NAME:key=value,...`` → ``(name, options)``; one clear error for a bad key or value."""
    name, _, rest = text.partition(":")
    if not name:
        raise SystemExit(f"--variant {text!r}: give NAME:key=value,... (NAME may not be empty)")
    options = dict(TRAIN)
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if key not in TRAIN or not sep:
            raise SystemExit(f"--variant {text!r}: unknown option {item!r}; valid keys: "
                             f"{', '.join(TRAIN)} (as key=value)")
        kind = type(TRAIN[key])
        try:
            options[key] = (value.lower() in ("1", "true", "yes")) if kind is bool else kind(value)
        except ValueError:
            raise SystemExit(f"--variant {text!r}: {key} must be a {kind.__name__}, "
                             f"got {value!r}") from None
    return name, options


def collect(episodes: int, seed: int, distractors: str, still: bool = False) -> dict:
    """Random-action (or, ``still``, all-zero-action) ``toy_reach`` episodes: ``image`` uint8
    [E, T + 1, 64, 64, 3], ``action`` [E, T, 2] (``action[:, t]`` leads from frame t to t + 1),
    ``agent`` and ``lookalike`` centres [E, T + 1, 2] (pixels / 64)."""
    import numpy as np

    from seex.envs import make_env

    env = make_env("toy_reach", distractors=distractors, seed=seed)
    rng = np.random.default_rng(seed)
    out = {"image": [], "action": [], "agent": [], "lookalike": []}
    for episode in range(episodes):
        obs, info = env.reset(seed=seed * 100_000 + episode)
        frames, centres, lookalike, actions = [obs["image"]], [info["state"][:2]], [
            info["distractor_state"]], []
        done = False
        while not done:
            action = (np.zeros(2) if still else rng.uniform(-1, 1, 2)).astype(np.float32)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            frames.append(obs["image"])
            centres.append(info["state"][:2])
            lookalike.append(info["distractor_state"])
            actions.append(action)
        for key, value in zip(out, (frames, actions, centres, lookalike), strict=True):
            out[key].append(np.stack(value))
    return {key: np.stack(value) for key, value in out.items()}


def build(options: dict):
    """The encoder (μ, log σ) and the inverse head g of one variant."""
    from torch import nn

    from seex.nets import MLP
    from seex.nets.conv import ConvEncoder

    class Encoder(nn.Module):
        def __init__(self, depth: int, dim: int):
            super().__init__()
            self.conv = ConvEncoder(depth)
            self.mean = nn.Linear(self.conv.outputs, dim)
            self.log_std = nn.Linear(self.conv.outputs, dim)

        def forward(self, image):
            hidden = self.conv(image)
            return self.mean(hidden), self.log_std(hidden).clamp(-6.0, 2.0)

    dim, steps = options["dim"], options["K"]
    return Encoder(options["depth"], dim), MLP(2 * dim + steps, 2, 2, 256)


def kl_per_frame(mean, log_std):
    """``KL(N(μ, σ²) ‖ N(0, I))`` per frame, nats."""
    return 0.5 * (mean.square() + (2 * log_std).exp() - 2 * log_std - 1).sum(-1)


def train(data: dict, options: dict, log) -> tuple:
    """Train one variant on ``data``; returns ``(encoder, head, curve)``."""
    import numpy as np
    import torch
    import torch.nn.functional as F

    from seex.augment import random_shift
    from seex.world_model.data import to_image

    torch.manual_seed(options["seed"])
    rng = np.random.default_rng(options["seed"])
    encoder, head = build(options)
    optimiser = torch.optim.Adam([*encoder.parameters(), *head.parameters()], options["lr"])
    images = torch.from_numpy(data["image"])
    actions = torch.from_numpy(data["action"])
    episodes, length = actions.shape[:2]
    steps, size = options["K"], options["batch"]
    if length <= steps:
        raise SystemExit(f"episodes of {length} steps are too short for K = {steps}")
    curve = []
    for step in range(options["steps"]):
        e = torch.from_numpy(rng.integers(0, episodes, size))
        k = torch.from_numpy(rng.integers(1, steps + 1, size))
        t = torch.from_numpy(rng.integers(0, length - steps, size))
        pairs = torch.stack([images[e, t], images[e, t + k]], 1)  # [B, 2, 64, 64, 3]
        if options["shift"]:
            pairs = random_shift(pairs, options["shift"])
        mean, log_std = encoder(to_image(pairs))
        embed = mean + log_std.exp() * torch.randn_like(mean)
        target = torch.zeros(size, 2) if options["zero_actions"] else actions[e, t]
        predicted = head(torch.cat([embed[:, 0], embed[:, 1], F.one_hot(k - 1, steps).float()],
                                   -1))
        inverse = 0.5 * (predicted - target).square().sum(-1).mean()
        kl = kl_per_frame(mean, log_std)
        bottleneck = kl.clamp(min=options["free_nats"]).mean()  # free nats 0: plain β · KL
        beta = options["beta"] if step >= options["warmup"] else 0.0
        loss = inverse + beta * bottleneck
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if step % 250 == 0 or step == options["steps"] - 1:
            point = [step, float(inverse.detach()), float(kl.detach().mean())]
            curve.append(point)
            log(f"  step {step}: inverse {point[1]:.3f}, KL {point[2]:.2f} nats")
    return encoder, head, curve


def ridge_r2(train_x, train_y, test_x, test_y) -> float:
    """Held-out R² of a ridge regression (features standardised on the training set)."""
    import numpy as np

    centre, scale = train_x.mean(0), train_x.std(0) + 1e-6
    x, xt = (train_x - centre) / scale, (test_x - centre) / scale
    y_mean = train_y.mean(0)
    weights = np.linalg.solve(x.T @ x + RIDGE * np.eye(x.shape[1]), x.T @ (train_y - y_mean))
    error = ((xt @ weights + y_mean - test_y) ** 2).sum()
    return float(1 - error / ((test_y - test_y.mean(0)) ** 2).sum())


def evaluate(encoder, head, options: dict, data: dict, held_out: dict, still: dict) -> dict:
    """The probe's numbers (module docstring) for a trained variant."""
    import numpy as np
    import torch
    import torch.nn.functional as F

    from seex.world_model.data import to_image

    def means(images):  # μ(o) for [E, T + 1, ...] frames, every second one
        frames = torch.from_numpy(images[:, ::2].reshape(-1, *images.shape[2:]))
        return torch.cat([encoder(to_image(chunk))[0] for chunk in frames.split(512)])

    def predict(episodes):  # g on every (t, t + 1) pair, k = 1
        frames = torch.from_numpy(episodes["image"])
        first = frames[:, :-1].reshape(-1, *frames.shape[2:])
        second = frames[:, 1:].reshape(-1, *frames.shape[2:])
        code = F.one_hot(torch.zeros(len(first), dtype=torch.long), options["K"]).float()
        out = [head(torch.cat([encoder(to_image(a))[0], encoder(to_image(b))[0], c], -1))
               for a, b, c in zip(first.split(512), second.split(512), code.split(512),
                                  strict=True)]
        return torch.cat(out).numpy()

    with torch.no_grad():
        features, held_features = means(data["image"]).numpy(), means(held_out["image"])
        kl = float(kl_per_frame(*encoder(to_image(torch.from_numpy(
            held_out["image"][:, ::10].reshape(-1, 64, 64, 3))))).mean())
        random_pred, still_pred = predict(held_out), predict(still)
    actions = held_out["action"].reshape(-1, 2)
    target = np.zeros_like(actions) if options["zero_actions"] else actions

    def centres(episodes, key):
        return episodes[key][:, ::2].reshape(-1, 2)

    return {
        "kl": kl,
        "inverse": float(0.5 * ((random_pred - target) ** 2).sum(-1).mean()),
        "chance": float(0.5 * target.var(0).sum()),
        "random_pred_norm": float(np.linalg.norm(random_pred, axis=-1).mean()),
        "random_action_norm": float(np.linalg.norm(actions, axis=-1).mean()),
        "swap_pred_norm": float(np.linalg.norm(still_pred, axis=-1).mean()),
        "r2_agent": ridge_r2(features, centres(data, "agent"), held_features.numpy(),
                             centres(held_out, "agent")),
        "r2_lookalike": ridge_r2(features, centres(data, "lookalike"), held_features.numpy(),
                                 centres(held_out, "lookalike")),
    }


def verdict(row: dict) -> str:
    """Which parts of the criterion a row meets (a control row: only its own part)."""
    result = row["result"]
    if row["options"]["zero_actions"]:
        return "control met" if result["r2_agent"] <= MAX_R2_CONTROL else "control fails"
    parts = {"agent": result["r2_agent"] >= MIN_R2_AGENT,
             "look-alike": result["r2_lookalike"] <= MAX_R2_LOOKALIKE,
             "swap": result["swap_pred_norm"] <= MAX_SWAP_RATIO * result["random_action_norm"]}
    failed = [name for name, ok in parts.items() if not ok]
    return "met" if not failed else "fails: " + ", ".join(failed)


def table(paths: list[Path]) -> str:
    """The markdown table of every variant in the files."""
    lines = ["| variant | options | episodes | minutes | KL (nats) | inverse / chance (held out) "
             "| ‖â‖ random / swap (‖a‖) | R² agent | R² look-alike | criterion |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for path in paths:
        report = json.loads(path.read_text())
        for name, row in report["variants"].items():
            options = ", ".join(f"{key}={value}" for key, value in row["options"].items()
                                if value != TRAIN[key]) or "defaults"
            r = row["result"]
            lines.append(
                f"| {name} | {options} | {report['data']['episodes']} | {row['seconds'] / 60:.1f} "
                f"| {r['kl']:.2f} | {r['inverse']:.3f} / {r['chance']:.3f} "
                f"| {r['random_pred_norm']:.3f} / {r['swap_pred_norm']:.3f} "
                f"({r['random_action_norm']:.3f}) | {r['r2_agent']:.3f} "
                f"| {r['r2_lookalike']:.3f} | {verdict(row)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=40, help="training episodes")
    parser.add_argument("--held-out", type=int, default=10, help="episodes for the probes")
    parser.add_argument("--swap-episodes", type=int, default=5,
                        help="all-zero-action episodes for the swap test")
    parser.add_argument("--distractors", default="driving")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--variant", action="append", default=[], metavar="NAME:key=value,...")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--table", type=Path, nargs="+", metavar="JSON")
    args = parser.parse_args(argv)
    if args.table:
        missing = [str(p) for p in args.table if not p.is_file()]
        if missing:
            raise SystemExit(f"--table: no such file {', '.join(missing)}")
        print(table(args.table))
        return 0
    if not args.variant or args.out is None:
        raise SystemExit("give at least one --variant NAME:key=value,... and --out FILE")
    variants = dict(parse_variant(text) for text in args.variant)
    if min(args.episodes, args.held_out, args.swap_episodes) < 1:
        raise SystemExit("--episodes, --held-out and --swap-episodes must be at least 1")
    existing = json.loads(args.out.read_text()) if args.out.is_file() else None
    data_options = {"episodes": args.episodes, "held_out": args.held_out,
                    "swap_episodes": args.swap_episodes, "distractors": args.distractors}
    if existing is not None and existing["data"] != data_options:
        raise SystemExit(f"{args.out} holds variants on other data ({existing['data']}); "
                         "give another --out")

    import torch

    from seex.machine import describe

    torch.set_num_threads(args.threads)
    start = time.time()
    data = collect(args.episodes, 1, args.distractors)
    held_out = collect(args.held_out, 2, args.distractors)
    still = collect(args.swap_episodes, 3, args.distractors, still=True)
    print(f"collected {data['image'].shape[0]} + {args.held_out} + {args.swap_episodes} "
          f"episodes in {time.time() - start:.0f} s", flush=True)
    report = existing or {"machine": {**describe(), "torch_threads": args.threads},
                          "data": data_options, "variants": {}}
    for name, options in variants.items():
        print(f"{name}: {options}", flush=True)
        begun = time.time()
        encoder, head, curve = train(data, options, lambda line: print(line, flush=True))
        result = evaluate(encoder, head, options, data, held_out, still)
        report["variants"][name] = {
            "options": options, "result": result, "curve": curve,
            "seconds": round(time.time() - begun, 1),
            "command": "python bench/grounded_probe.py " + " ".join(sys.argv[1:])}
        print(f"{name}: {json.dumps(result)}", flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(table([args.out]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
