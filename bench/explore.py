"""How the exploring actors behave at the CPU study's toy sizes (a benchmark, not a test).

Each job is one real ``seex pretrain`` (1000 random seed frames, then one update every 10
frames, ``--updates`` updates, 300 by default: 4000 frames; ``small`` preset; ``--task``,
``toy_reach`` by default; ``--distractors``, video by default; one torch thread), run in its
own process, ``--workers`` at a time (2 on a 2-core machine). For every run it reports, over the
actions collected after the seed frames, the share of action components with ``|a| > 0.99``
and the mean ``|a|`` (the training loop's ``pretrain/action/*`` windows), the actor's σ and
``|μ|`` in imagination at the end (``pretrain/actor/*``), and the coverage of the visited
positions against as many episodes of uniform random actions (``seex analyze coverage``: the
20 × 20 grid's visited share, the entropy of its visit counts, the share of steps at a wall,
the share of episodes reaching the far corner's quarter, and the kNN entropy).

``--control`` adds, for every seex agent and variant, its null control: the same run with
``agent.intrinsic.scale=0`` (variant ``<name>-null``), whose coverage is then measured beside
the run's (``seex analyze coverage control=``). ``--check`` exits 1 unless every run beats both
random actions and its null control (where there is one) by at least :data:`MARGIN` grid
coverage (the sanity stage's criterion; the null controls are not judged).

A job whose run directory holds a finished run of the same job is not run again (it is only
measured), so a grid of jobs can be run a few at a time with the same ``--root``.

For SeeX runs it also records each branch's KL and the mask's mean along the run;
``--table FILE --branches`` prints, per run, the final values and whether the endo branch has
collapsed (its KL below the free nats: the exo branch then holds what moves).

``--study ROOT`` prints the same for the runs of a ``seex study`` (each part's coverage
analyses, ``<ROOT>/<part>/analysis/coverage_*.json``, beside the branch KLs at the end of the
run's ``metrics.jsonl``): whether the branch SeeX's reward reads held anything in the runs a
claim rests on.

``--variant NAME:OVERRIDE,OVERRIDE`` adds a variant of every agent (any ``seex pretrain``
override); the defaults are variant ``default``. ``--reference DIR`` adds URLB-pixels'
Plan2Explore (a checkout of mazpie/mastering-urlb; ``bench/parity.py`` prepares a scratch copy
of it) in the *same* loop: the run is ``seex pretrain agent=plan2explore`` with the agent
replaced, in that process, by :class:`ReferenceAgent` (the reference's ``Plan2Explore`` at the
seex config's sizes and hyper-parameters, acting with its own encoder, RSSM and actor and
updating with its own ``update``), so that both implementations see the same environments,
replay, batches, schedule and analysis. The reference's heads are rebuilt at seex's width
(``intrinsic.units``; the reference sizes them to the embedding) and learn at seex's
``intrinsic_lr``.

    python bench/explore.py --agents seex plan2explore --seeds 0 1 2 --check
    python bench/explore.py --agents plan2explore --seeds 0 1 2 --reference ../mastering-urlb
    python bench/explore.py --agents seex --seeds 0 --variant v3:agent.behavior.critic_init=zero
    python bench/explore.py --task toy_explore --distractors none --updates 1000 \
        --agents plan2explore --seeds 0 --control --check

Writes ``--out`` (default ``bench/results/explore.json``) with the machine, every run's numbers
and its curves; the runs stay in ``--root``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
#: The study's toy_reach part, whose pre-training every job runs (seed frames, update period,
#: preset, task), one torch thread, the behaviour logged every 25 updates.
GRID = Path(__file__).resolve().parents[1] / "seex" / "configs" / "grid" / "cpu_study_toy.yaml"
#: Updates of every job: 300, the size docs/parity.md's behaviour tables were measured at (the
#: study itself now pre-trains for longer: the grid's ``pretrain_frames``).
UPDATES = 300


def study_options(grid: Path = GRID, updates: int = UPDATES, task: str = "") -> list[str]:
    """The ``seex pretrain`` options of the study's toy runs (from ``grid``), run to
    ``updates`` updates, on ``task`` (empty: the grid's)."""
    import yaml

    spec = yaml.safe_load(grid.read_text())
    extra = {o.partition("=")[0]: o for o in spec["extra"]}
    seed_frames = int(extra["train.seed_frames"].partition("=")[2])
    every = int(extra["train.train_every"].partition("=")[2])
    return [f"task={task or spec['tasks'][0]}", f"preset={spec['preset']}",
            f"frames={seed_frames + updates * every}", "snapshots=[]", extra["train.seed_frames"],
            extra["train.train_every"], "train.log_every=250", "train.checkpoint_every=0",
            "train.media_every=0", "logger.progress=false", "logger.tensorboard=false"]


STUDY = study_options()
#: The least grid coverage by which an explorer beats random actions and its null control.
MARGIN = 0.15
#: The null control's override (variant ``<name>-null``).
NULL = "agent.intrinsic.scale=0"
BEHAVIOUR = ("pretrain/action/saturated", "pretrain/action/mean_abs", "pretrain/actor/std",
             "pretrain/actor/mean_abs", "pretrain/actor/saturated")
#: Which branch holds the content (SeeX): each branch's KL (nats; the free nats, 1, bound the
#: gradient below) and the mask's mean, logged beside the behaviour.
BRANCHES = ("pretrain/wm/endo/kl_value", "pretrain/wm/exo/kl_value", "pretrain/wm/mask_mean")
#: An endo KL below this (the free nats) at the end: the endo branch has collapsed.
COLLAPSED_KL = 1.0


# ------------------------------------------------------------------------ the reference
def reference_agent_class():
    """:class:`ReferenceAgent`, defined on first use (it needs torch and the reference)."""
    import numpy as np
    import torch
    from torch import nn

    class ReferenceAgent(nn.Module):
        """URLB-pixels' Plan2Explore behind the interface seex's training loop calls (``act``,
        ``update``, ``state_dict``), at a seex ``AgentConfig``'s sizes and hyper-parameters.
        Its ``actor/std`` and ``actor/mean_abs`` are the actor's on the imagined states its
        actor loss reads (all but the last two; seex's: along its whole imagination)."""

        def __init__(self, source: Path, config: Any, action_size: int,
                     decoder: str = "elu"):
            super().__init__()
            import parity

            modules = parity.import_reference(parity.prepare_reference(source))
            cfg, settings = parity.reference_config(modules.scratch, config, "plan2explore")
            cfg = parity.with_seex_settings(cfg, config)
            self.ref = parity.build_reference(modules, cfg, settings, "plan2explore",
                                              action_size)
            ref, common = self.ref, modules.common
            disagreement = type(ref.disagreement)
            ref.disagreement = disagreement(ref.wm.inp_size, action_size, config.intrinsic.units,
                                            n_models=config.intrinsic.heads,
                                            pred_dim=ref.wm.embed_dim)
            ref.disagreement_opt = common.Optimizer(
                "disagreement", ref.disagreement.parameters(),
                **dict(cfg.model_opt, lr=config.optim.intrinsic_lr), use_amp=False)
            if decoder == "identity":  # seex's: the image mean ends with the conv
                ref.wm.heads["decoder"]._conv_model[-1] = nn.Identity()
            ref.requires_grad_(requires_grad=False)
            self.action_size, self.device, self.step = action_size, "cpu", 0
            self.actor_stats: dict[str, float] = {}
            ref._task_behavior.actor.register_forward_hook(self._record_actor)

        def _record_actor(self, module, inputs, output) -> None:
            base = output.base_dist
            self.actor_stats = {"actor/std": float(base.scale.mean()),
                                "actor/mean_abs": float(base.loc.abs().mean())}

        @torch.no_grad()
        def act(self, obs: dict, state, mode: str = "train"):
            wm, actor = self.ref.wm, self.ref._task_behavior.actor
            image = torch.as_tensor(np.asarray(obs["image"])).permute(0, 3, 1, 2)
            is_first = torch.as_tensor(np.asarray(obs["is_first"]))
            n = len(image)
            if state is None:
                latent = wm.rssm.initial(n)
                action = torch.zeros(n, self.action_size)
            else:
                latent, action = state
            data = wm.preprocess({"observation": image, "reward": torch.zeros(n),
                                  "is_first": is_first, "is_terminal": torch.zeros(n)})
            latent, _ = wm.rssm.obs_step(latent, action, wm.encoder(data), is_first,
                                         mode == "train")
            policy = actor(wm.rssm.get_feat(latent))
            action = policy.sample() if mode == "train" else policy.mean
            return action.numpy(), (latent, action)

        def update(self, batch: dict, reward: str = "intrinsic",
                   world_model_only: bool = False) -> dict[str, float]:
            import parity

            if reward != "intrinsic" or world_model_only:
                raise SystemExit("the reference agent here only pre-trains Plan2Explore")
            _, metrics = self.ref.update(parity.reference_batch(batch), self.step)
            self.step += 1
            values = {k: torch.as_tensor(v) for k, v in metrics.items()}
            out = {f"ref/{k}": float(v.reshape(())) for k, v in values.items() if v.numel() == 1}
            return {**out, **self.actor_stats}

    return ReferenceAgent


def run_job(job: dict) -> None:
    """One pre-training (in this process): seex's agent, or the reference's in its place."""
    import torch

    torch.set_num_threads(1)
    sys.path.insert(0, str(HERE))
    from seex.cli import main
    from seex.run import commands

    if job["impl"] == "reference":
        cls = reference_agent_class()

        def build(agent_config, env, device_name="auto"):
            from omegaconf import OmegaConf

            from seex.agent import AgentConfig

            config = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(AgentConfig),
                                                         agent_config))
            return cls(Path(job["reference"]), config, env.action_space.shape[0],
                       job.get("reference_decoder", "elu"))

        commands.build_agent = build  # built after the run seeds torch with its seed
    options = {o.partition("=")[0]: o for o in [
        f"agent={job['agent']}", f"seed={job['seed']}", f"distractors={job['distractors']}",
        *job["study"], *job["overrides"], f"run_dir={job['run_dir']}"]}  # a variant's value wins
    code = main(["pretrain", *options.values()])
    raise SystemExit(code)


# --------------------------------------------------------------------------- the analysis
#: The coverage measures of a row (``seex analyze coverage``'s names → the row's), each beside
#: random actions' (``<name>_random``) and the null control's (``<name>_control``).
MEASURES = {"grid_coverage": "grid", "knn_entropy": "knn", "grid_entropy": "grid_entropy",
            "wall_share": "wall_share", "far_quarter": "far_quarter"}


def summarise(run_dir: Path, control: Path | None = None) -> dict[str, Any]:
    """A finished run's behaviour (the windows after the seed frames) and coverage, beside
    random actions' and, with ``control``, its null control's."""
    from seex.analysis.coverage import run_coverage
    from seex.jsonio import read_jsonl

    lines = [line for line in read_jsonl(run_dir / "metrics.jsonl") if "frame" in line]
    curves = {key: [[line["frame"], line[key]] for line in lines if line.get(key) is not None]
              for key in (*BEHAVIOUR, *BRANCHES)}
    collected = [v for _, v in curves["pretrain/action/saturated"]]
    magnitude = [v for _, v in curves["pretrain/action/mean_abs"]]
    coverage = run_coverage(run_dir, episodes=0, control=control)
    last = {key.removeprefix("pretrain/"): values[-1][1] for key, values in curves.items()
            if values and key.startswith(("pretrain/actor/", "pretrain/wm/"))}
    row = {"saturated": sum(collected) / max(len(collected), 1),
           "mean_abs": sum(magnitude) / max(len(magnitude), 1),
           "final": last, "verified": coverage["verified"], "curves": curves,
           "control_dir": str(control) if control is not None else None}
    sides = {"": "run", "_random": "baseline", "_control": "control"}
    for suffix, side in sides.items():
        for name, key in MEASURES.items():
            if side in coverage:
                row[key + suffix] = coverage[side].get(name)
    row["headings"] = headings(run_dir)
    row["saturated_replayed"] = coverage["run"]["saturated"]  # the measured episodes' actions
    if control is not None:
        row["saturated_control"] = coverage["control"]["saturated"]
    return row


def headings(run_dir: Path, window: int = 10) -> list[dict[str, Any]]:
    """Where the collected actions point: the mean action of each ``window`` of episodes after
    the seed frames (``{"episodes": [first, last], "mean": [A floats]}``), read from the replay
    files. On ``toy_explore`` the disc starts in the corner of the least ``x`` and ``y``, so a
    mean with a negative component pushes into a wall of that corner."""
    import numpy as np
    from omegaconf import OmegaConf

    files = sorted((run_dir / "replay").glob("*.npz"))
    seed_frames = OmegaConf.load(run_dir / "config.yaml").train.seed_frames
    frames, first = 0, len(files)
    for index, path in enumerate(files):  # the first episode collected after the seed frames
        if frames >= seed_frames:
            first = index
            break
        frames += int(path.stem.partition("-")[2]) - 1
    out = []
    for start in range(first, len(files), window):
        chunk = files[start:start + window]
        actions = np.concatenate([np.load(path)["action"][1:] for path in chunk])
        out.append({"episodes": [start, start + len(chunk) - 1],
                    "mean": [round(float(v), 3) for v in actions.mean(0)]})
    return out


def probe(run_dir: Path, starts: int = 16, seed: int = 0) -> dict[str, float]:
    """Where the final agent's raw disagreement (before its normaliser) is high: the mean over
    ``H`` imagined steps from the posteriors of ``starts`` replay chunks, with constant actions
    ``c · d`` (``d`` a random direction per start, scaled to a largest component of 1), with
    uniform random actions, and with the actor's samples. A reward that grows with ``c`` pays
    the actor for speed wherever it is."""
    import torch

    from seex.intrinsic.disagreement import disagreement
    from seex.replay import Replay
    from seex.run.snapshot import open_snapshot

    snapshot = open_snapshot(sorted((run_dir / "snapshots").glob("*.pt"))[-1])
    agent = snapshot.agent(snapshot.env(), "cpu")
    if agent.both:
        return {}  # the actor reads [s⁺, s⁻]: not probed
    generator = torch.Generator().manual_seed(seed)
    replay = Replay(run_dir / "replay", length=agent.config.batch_length, seed=seed)
    horizon = agent.config.behavior.horizon
    with torch.no_grad(), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)  # the latents' and the actor's samples: the same every call
        data = agent.prepare(replay.sample(starts))
        post = agent.world_model.loss(data, False, int(agent.updates)).observed["endo"].post
        start = {"endo": post.flatten()}
        size = start["endo"].feat().shape[0]
        direction = torch.randn(size, agent.action_size, generator=generator)
        direction = direction / direction.abs().amax(-1, keepdim=True)
        policies = {f"c={c}": functools.partial(constant, c * direction)
                    for c in (0.0, 0.5, 1.0)}
        policies["uniform"] = lambda feat: torch.rand(
            size, agent.action_size, generator=generator) * 2 - 1
        policies["actor"] = lambda feat: agent.behavior.actor(feat).rsample()[0]
        out = {}
        for name, policy in policies.items():
            imagined = agent.world_model.imagine(start, horizon, policy)
            predictions = agent.intrinsic.predict(imagined.endo.feat()[:, :-1], imagined.action)
            out[name] = float(disagreement(predictions).mean())
    return out


def constant(action, feat):
    """A policy that takes ``action [N, A]`` whatever the features."""
    return action


def passes(row: dict) -> bool:
    """The sanity stage's criterion (module docstring): at least :data:`MARGIN` more grid
    coverage than random actions and than the null control, where the row has one."""
    beats_random = row["grid"] - row["grid_random"] >= MARGIN
    control = row.get("grid_control")
    return beats_random and (control is None or row["grid"] - control >= MARGIN)


# ---------------------------------------------------------------------------------- main
def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="*", default=["seex", "plan2explore"],
                        help="seex's agents to run (none: only the reference)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--variant", action="append", default=[],
                        help="NAME:OVERRIDE,OVERRIDE (repeatable); 'default' is always run "
                        "unless --no-default")
    parser.add_argument("--no-default", action="store_true")
    parser.add_argument("--reference", type=Path, help="a checkout of mazpie/mastering-urlb")
    parser.add_argument("--reference-decoder", choices=["elu", "identity"], default="elu",
                        help="the reference's last decoder activation: its own ELU, or none "
                        "(seex's decoder)")
    parser.add_argument("--distractors", default="driving")
    parser.add_argument("--task", default="", help="the toy task (default: the study's)")
    parser.add_argument("--updates", type=int, default=UPDATES, help="updates of every run")
    parser.add_argument("--control", action="store_true",
                        help=f"also run each seex agent's null control ({NULL})")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--root", type=Path, default=Path("/tmp/seex-explore"))
    parser.add_argument("--out", type=Path, default=HERE / "results" / "explore.json")
    parser.add_argument("--check", action="store_true")
    parser.add_argument("--table", nargs="+", type=Path, metavar="JSON",
                        help="print the markdown table of finished results and exit")
    parser.add_argument("--branches", action="store_true",
                        help="with --table: each SeeX run's branch KLs and mask mean instead")
    parser.add_argument("--coverage", action="store_true",
                        help="with --table: the coverage measures beside the null control's "
                        "and random actions', and the criterion, instead")
    parser.add_argument("--headings", action="store_true",
                        help="with --table: each run's mean collected action per 10 episodes "
                        "instead")
    parser.add_argument("--study", type=Path, metavar="ROOT",
                        help="print each run of the seex study under ROOT: its coverage "
                        "beside the branches' KLs, and exit")
    parser.add_argument("--job", help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def jobs_of(args: argparse.Namespace) -> list[dict]:
    """Every job of the command line: each variant of each agent (and its null control with
    ``--control``; the reference with the first variant), each seed."""
    variants = [] if args.no_default else [("default", [])]
    for text in args.variant:
        name, _, overrides = text.partition(":")
        variants.append((name, [o for o in overrides.split(",") if o]))
    study = study_options(updates=args.updates, task=args.task)
    task = study[0].partition("=")[2]
    jobs = []
    for number, (name, overrides) in enumerate(variants):
        implementations = [(agent, "seex", name, overrides) for agent in args.agents]
        if args.control:
            implementations += [(agent, "seex", f"{name}-null", [*overrides, NULL])
                                for agent in args.agents]
        if args.reference is not None and number == 0:
            implementations.append(("plan2explore", "reference", name, overrides))
        for agent, impl, variant, options in implementations:
            for seed in args.seeds:
                label = agent if impl == "seex" else "reference:plan2explore"
                run_dir = args.root / (f"{label.replace(':', '_')}-{variant}-{args.distractors}-"
                                       f"{seed}" + ("" if task == "toy_reach" else f"-{task}")
                                       + ("" if args.updates == UPDATES else f"-u{args.updates}"))
                jobs.append({"agent": agent, "impl": impl, "variant": variant, "label": label,
                             "overrides": options, "seed": seed, "run_dir": str(run_dir),
                             "distractors": args.distractors, "study": study,
                             "reference": str(args.reference) if impl == "reference"
                             else None})  # a seex run's job is the same with or without it
                if impl == "reference" and args.reference_decoder != "elu":
                    jobs[-1]["reference_decoder"] = args.reference_decoder
    for job in jobs:  # each run's null control: the same agent, variant and seed, scale 0
        control = [other["run_dir"] for other in jobs if other["impl"] == "seex"
                   and other["variant"] == f"{job['variant']}-null"
                   and other["seed"] == job["seed"]
                   and other["agent"] == ("plan2explore" if job["impl"] == "reference"
                                          else job["agent"])]
        job["control"] = control[0] if control else None
    return jobs


def launch(job: dict) -> float:
    """Run ``job`` in a child process (one thread) unless the same job finished its run
    already (``bench_job.json`` in the run directory: the job and its wall time); returns its
    wall time."""
    run_dir = Path(job["run_dir"])
    record = run_dir / "bench_job.json"
    job = {k: v for k, v in job.items() if k != "control"}  # the run does not depend on it
    if (run_dir / "done.json").is_file():
        done = json.loads(record.read_text()) if record.is_file() else {}
        if done.get("job") != job:
            raise SystemExit(f"{run_dir} holds a run of another job (or of none); remove it or "
                             "give another --root")
        seconds = done["seconds"]
    else:
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        log = run_dir.with_suffix(".log")
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        with open(log, "w") as out:
            code = subprocess.call([sys.executable, __file__, "--job", json.dumps(job)],
                                   stdout=out, stderr=subprocess.STDOUT, env=env)
        if code != 0:
            raise SystemExit(f"{job['label']} {job['variant']} seed {job['seed']} failed "
                             f"({code}): see {log}")
        seconds = round(time.perf_counter() - start, 1)
        record.write_text(json.dumps({"job": job, "seconds": seconds}))
    return seconds


def measure(job: dict, seconds: float) -> dict:
    """The row of a finished job: its behaviour, coverage (beside its null control's) and, for
    seex's disagreement agents, the disagreement probe."""
    control = Path(job["control"]) if job.get("control") else None
    row = {**{k: job[k] for k in ("label", "variant", "seed", "overrides", "run_dir")},
           "seconds": seconds, **summarise(Path(job["run_dir"]), control)}
    if job["impl"] == "seex" and job["agent"] in ("seex", "plan2explore"):
        row["disagreement"] = probe(Path(job["run_dir"]))
    return row


def markdown(rows: list[dict]) -> str:
    """One line per run and variant (``docs/parity.md``): the behaviour, the coverage against
    random actions' and the disagreement probe (relative to uniform actions')."""
    lines = ["| run | seed | saturated | mean \\|a\\| | σ (end) | \\|μ\\| (end) | grid "
             "| random's | kNN entropy | random's | disagreement c=1 / c=0 | actor's / "
             "uniform's |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in sorted(rows, key=lambda r: (r["variant"], r["label"], r["seed"])):
        final, probe = row["final"], row.get("disagreement") or None
        ratios = (f"{probe['c=1.0'] / probe['c=0.0']:.3f} | {probe['actor'] / probe['uniform']:.3f}"
                  if probe else "— | —")
        lines.append(
            f"| {row['label']} {row['variant']} | {row['seed']} | {row['saturated']:.2f} | "
            f"{row['mean_abs']:.2f} | {final.get('actor/std', float('nan')):.2f} | "
            f"{final.get('actor/mean_abs', float('nan')):.2f} | {row['grid']:.3f} | "
            f"{row['grid_random']:.3f} | {row['knn']:.2f} | {row['knn_random']:.2f} | {ratios} |")
    return "\n".join(lines)


def coverage_markdown(rows: list[dict]) -> str:
    """One line per run (``--table --coverage``): its grid coverage beside its null control's
    and random actions', the margins the criterion reads, then each of the other coverage
    measures as run / null control / random, the saturated share of the measured episodes'
    actions as run / null control, the run's minutes and the verdict."""
    def three(row: dict, key: str, digits: int = 2) -> str:
        values = [row.get(key), row.get(f"{key}_control"), row.get(f"{key}_random")]
        return " / ".join("—" if v is None else f"{v:.{digits}f}" for v in values)

    lines = ["| run | seed | grid | null control's | random's | − null | − random | far quarter "
             "| grid entropy | wall share | saturated | minutes | ≥ 0.15 over both |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in sorted(rows, key=lambda r: (r["variant"], r["label"], r["seed"])):
        control = row.get("grid_control")
        null = "—" if control is None else f"{control:.3f}"
        less_null = "—" if control is None else f"{row['grid'] - control:+.3f}"
        saturated = f"{row.get('saturated_replayed', row['saturated']):.2f}" + (
            "" if row.get("saturated_control") is None else f" / {row['saturated_control']:.2f}")
        judged = ("control" if row["variant"].endswith("-null")
                  else "yes" if passes(row) else "no")
        lines.append(
            f"| {row['label']} {row['variant']} | {row['seed']} | {row['grid']:.3f} | {null} | "
            f"{row['grid_random']:.3f} | {less_null} | {row['grid'] - row['grid_random']:+.3f} | "
            f"{three(row, 'far_quarter')} | {three(row, 'grid_entropy')} | "
            f"{three(row, 'wall_share')} | {saturated} | {row['seconds'] / 60:.1f} | {judged} |")
    return "\n".join(lines)


def heading_markdown(rows: list[dict], windows: int = 5) -> str:
    """One line per run: the mean collected action of its first ``windows`` windows of 10
    episodes after the seed frames and of its last (:func:`headings`; read from the run's
    replay where the row predates them)."""
    lines = ["| run | seed | " + " | ".join(f"policy episodes {10 * i + 1}–{10 * i + 10}"
                                             for i in range(windows)) + " | last 10 |",
             "|---|---|" + "---|" * (windows + 1)]
    for row in rows:
        found = row.get("headings") or headings(Path(row["run_dir"]))
        picked = [*found[:windows], found[-1]]
        cells = ["(" + ", ".join(f"{v:+.2f}" for v in w["mean"]) + ")" for w in picked]
        lines.append(f"| {row['label']} {row['variant']} | {row['seed']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def branch_markdown(rows: list[dict]) -> str:
    """One line per SeeX run: which branch holds the content at the end (``--branches``). The
    endo branch has collapsed when its KL is below the free nats (1): its posterior then says
    almost nothing beyond its prior."""
    lines = ["| run | seed | endo KL | exo KL | mask mean | endo collapsed |",
             "|---|---|---|---|---|---|"]
    for row in sorted(rows, key=lambda r: (r["variant"], r["label"], r["seed"])):
        final = row["final"]
        if "wm/endo/kl_value" not in final or "wm/exo/kl_value" not in final:
            continue
        endo = final["wm/endo/kl_value"]
        lines.append(f"| {row['label']} {row['variant']} | {row['seed']} | {endo:.2f} | "
                     f"{final['wm/exo/kl_value']:.2f} | "
                     f"{final.get('wm/mask_mean', float('nan')):.3f} | "
                     f"{'yes' if endo < COLLAPSED_KL else 'no'} |")
    return "\n".join(lines)


def study_rows(root: Path) -> list[dict]:
    """One row per coverage analysis of a ``seex study`` under ``root``: its part, method,
    seed, grid coverage, random actions', wall share and, from the run's ``metrics.jsonl``,
    the last logged value of each of :data:`BRANCHES` (absent for methods without branches)."""
    rows = []
    for path in sorted(root.glob("*/analysis/coverage_*.json")):
        found = json.loads(path.read_text())
        last: dict[str, float] = {}
        for line in (Path(found["run_dir"]) / "metrics.jsonl").read_text().splitlines():
            record = json.loads(line)
            last |= {key.removeprefix("pretrain/"): record[key] for key in BRANCHES
                     if record.get(key) is not None}
        rows.append({"part": path.parent.parent.name, "agent": found["agent"],
                     "seed": int(found["run_dir"].rsplit("/s", 1)[1]),
                     "grid": found["run"]["grid_coverage"],
                     "grid_random": found["baseline"]["grid_coverage"],
                     "wall_share": found["run"]["wall_share"], "final": last})
    return rows


def study_markdown(rows: list[dict]) -> str:
    """``--study``: per run, the coverage beside the KLs of its latent states (``endo KL`` is
    the only one of a method with one latent state, which logs it under the endo name) and the
    mask's mean (``n/a`` where there is none)."""
    lines = ["| part | method | seed | grid | random | wall share | endo KL | exo KL | "
             "mask mean | endo collapsed |", "|---|---|---|---|---|---|---|---|---|---|"]

    def cell(value: float | None, digits: int) -> str:
        return "n/a" if value is None else f"{value:.{digits}f}"

    for row in sorted(rows, key=lambda r: (r["part"], r["agent"], r["seed"])):
        final = row["final"]
        endo = final.get("wm/endo/kl_value")
        collapsed = "n/a" if endo is None else "yes" if endo < COLLAPSED_KL else "no"
        lines.append(f"| {row['part']} | {row['agent']} | {row['seed']} | {row['grid']:.3f} | "
                     f"{row['grid_random']:.3f} | {row['wall_share']:.3f} | {cell(endo, 2)} | "
                     f"{cell(final.get('wm/exo/kl_value'), 2)} | "
                     f"{cell(final.get('wm/mask_mean'), 3)} | {collapsed} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.study:
        print(study_markdown(study_rows(args.study)))
        return 0
    if args.job:
        run_job(json.loads(args.job))
    if args.table:
        rows = [row for path in args.table for row in json.loads(path.read_text())["runs"]]
        table = (branch_markdown if args.branches else coverage_markdown if args.coverage
                 else heading_markdown if args.headings else markdown)
        print(table(rows))
        return 0
    sys.path.insert(0, str(HERE))
    from timing import machine

    jobs = jobs_of(args)
    with ThreadPoolExecutor(max_workers=args.workers) as pool:
        seconds = list(pool.map(launch, jobs))
    rows = [measure(job, took) for job, took in zip(jobs, seconds, strict=True)]
    print(f"{'run':34} {'seed':>4} {'sat.':>5} {'|a|':>5} {'σ':>5} {'|μ|':>5} "
          f"{'grid':>5} {'rand.':>5} {'kNN':>6} {'rand.':>6}")
    for row in rows:
        final = row["final"]
        print(f"{row['label'] + ' ' + row['variant']:34} {row['seed']:>4} "
              f"{row['saturated']:5.2f} {row['mean_abs']:5.2f} "
              f"{final.get('actor/std', float('nan')):5.2f} "
              f"{final.get('actor/mean_abs', float('nan')):5.2f} {row['grid']:5.3f} "
              f"{row['grid_random']:5.3f} {row['knn']:6.2f} {row['knn_random']:6.2f}"
              f"{verdict(row)}")
    print("raw disagreement in imagination, relative to uniform random actions':")
    for row in rows:
        if "disagreement" in row:
            found = row["disagreement"]
            print(f"  {row['label'] + ' ' + row['variant']:34} {row['seed']:>4} " + " ".join(
                f"{name} {value / found['uniform']:.3f}" for name, value in found.items()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": {**machine(), "torch_threads": 1,
                                                "workers": args.workers},
                                    "study": jobs[0]["study"] if jobs else STUDY,
                                    "distractors": args.distractors, "margin": MARGIN,
                                    "runs": rows}, indent=1))
    print(f"wrote {args.out}")
    judged = [row for row in rows if not row["variant"].endswith("-null")]
    return 1 if args.check and not all(passes(row) for row in judged) else 0


def verdict(row: dict) -> str:
    """What the printed line says of the criterion (the null controls are not judged)."""
    if row["variant"].endswith("-null"):
        return "  (null control)"
    return "" if passes(row) else "  (fails)"


if __name__ == "__main__":
    sys.exit(main())
