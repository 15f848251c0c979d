"""``seex demo`` (what ``make demo`` runs): the main job end to end at a CPU-friendly size.

SeeX pre-training on distracted walker → fine-tuning on walker_walk → evaluation → the learned
mask scored against the true walker mask → ``seex report`` over the two runs, with the same
commands a user types (printed before each step), then a short summary.

The sizes are meant for a 2-core CPU: pre-training makes one update per 6 frames instead of the
``small`` preset's 20 (1000 updates), where the demo's pre-training curve found the walker
(``bench/curves.py --setting demo``, ``docs/results.md``: mask IoU 0.39 to 0.69 from update 239
to 1433 on seed 0). Fine-tuning is short (100 updates): the demo shows the separation and the
pipeline, not the paper's scores (those need ``preset=paper`` and 2M frames on a GPU).

Measured with ``seex demo seed=N`` at these sizes on a 2-core AMD EPYC without native bf16
(fp32, 2 torch threads, torch 2.13.0+cpu), each alone on the machine: seed 1 took 28.5
minutes and scored mask IoU 0.010 (an all-ones mask: 0.101), seed 2 took 25.5 minutes and
scored 0.497 (all-ones: 0.109). On seed 1 the exo image draws the walker, lying still on the
floor, and the mask stays off it: the mask the training loop reaches depends on the run.
``seed=1 seed_frames=4000 pretrain_frames=10000`` (the same 1000 updates after twice the
random-action frames) took 17.7 minutes on the same kind of machine and scored 0.019
(all-ones: 0.105), failing the same way.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

from seex.errors import SeexError
from seex.jsonio import write_json
from seex.options import help_text, opt, parse, wants_help


@dataclass
class DemoConfig:
    """``seex demo``: pre-train → fine-tune → evaluate → separation → report, on the CPU."""

    out: str = opt("demo_runs", "folder for the two run directories, the report and the summary")
    task: str = opt("walker_walk", "fine-tuning task (pre-training uses its domain's primal task)")
    distractors: str = opt("driving", "distractor set of both phases")
    preset: str = opt("small", "preset of both phases")
    ablation: str = opt("none", "ablation preset of the pre-training (e.g. exclusive)")
    pretrain_frames: int = opt(8000, "pre-training frames")
    seed_frames: int = opt(0, "random-action frames before pre-training's updates start "
                              "(URLB-pixels' num_seed_frames); 0 = the preset's (small: 2000)")
    train_every: int = opt(6, "pre-training frames per update (the small preset: 20)")
    finetune_frames: int = opt(3000, "fine-tuning frames")
    finetune_seed_frames: int = opt(1000, "fine-tuning frames collected by the pre-trained actor "
                                          "before updates start (the small preset: 2000)")
    eval_episodes: int = opt(2, "evaluation episodes")
    separation_episodes: int = opt(2, "fresh episodes the mask is scored on")
    render: str = opt("fast", "render quality (fast keeps the demo within its time on a CPU)")
    seed: int = opt(0, "seed")


def demo(argv: list[str]) -> dict:
    """Run the demo; returns the summary (also written to ``<out>/summary.json``)."""
    from seex.analysis.commands import ReportConfig, SeparationConfig, separation
    from seex.analysis.report import write_report
    from seex.machine import describe, summary
    from seex.run import estimate
    from seex.run.hydra_app import run_command

    if wants_help(argv):
        print(help_text("demo", DemoConfig))
        return {}
    cfg = parse(DemoConfig, argv, "demo")
    if cfg.seed_frames < 0:
        raise SeexError(f"seed_frames={cfg.seed_frames} must be >= 0 (0 = the preset's)")
    out = Path(cfg.out)
    pretrain_dir, finetune_dir = out / "pretrain", out / f"finetune_{cfg.task}"
    common = common_options(cfg)
    pretrain = pretrain_options(cfg, pretrain_dir)
    snapshot = pretrain_dir / "snapshots" / f"snapshot_{cfg.pretrain_frames}.pt"
    finetune = [f"snapshot={snapshot}", f"task={cfg.task}", f"frames={cfg.finetune_frames}",
                f"train.seed_frames={cfg.finetune_seed_frames}",
                f"train.eval_every={cfg.finetune_frames}",
                f"train.eval_episodes={cfg.eval_episodes}", f"run_dir={finetune_dir}",
                f"train.media_every={max(cfg.finetune_frames // 2, 1)}", *common]
    masks_file, strip = out / "separation.json", out / "separation.png"
    analyze = [f"snapshot={snapshot}", f"episodes={cfg.separation_episodes}",
               f"out={masks_file}", f"strip={strip}"]
    report = [f"runs={out}/**/result.json", f"out={out / 'report'}"]
    pretrain_updates, finetune_updates = _updates(cfg)
    print(f"seex demo on {summary(describe('cpu'))}: {pretrain_updates} pre-training "
          f"updates, {finetune_updates} fine-tuning updates; the expected time follows the "
          "first measured updates", flush=True)
    _say("seex pretrain " + " ".join(pretrain))
    with estimate.listen(functools.partial(_expect_all, cfg, finetune_updates)):
        run_command("pretrain", pretrain)
    _say("seex finetune " + " ".join(finetune))
    run_command("finetune", finetune)
    _say("seex analyze separation " + " ".join(analyze))
    masks = separation(parse(SeparationConfig, analyze, "analyze"))
    _say("seex report " + " ".join(report))
    write_report(parse(ReportConfig, report, "report"))
    result = json.loads((finetune_dir / "result.json").read_text())
    page = out / "report" / "index.html"
    summary = {"finetune": result, "separation": {k: masks[k] for k in (
        "mask_iou", "soft_iou", "agent_area", "mask_area", "action_nats") if k in masks},
        "strip": str(strip), "report": str(page),
        "run_dirs": [str(pretrain_dir), str(finetune_dir)]}
    write_json(out / "summary.json", summary)
    _say("summary")
    print(f"  learned mask IoU with the true agent mask: {masks['mask_iou']:.3f} "
          f"(an all-ones mask scores {masks['agent_area']:.3f}; {cfg.separation_episodes} fresh "
          f"episodes)")
    print(f"  normalised score on {cfg.task}: {result['normalized_score']:.3f} "
          f"(return {result['return_mean']:.1f} / expert; {cfg.finetune_frames} FT frames after "
          f"{cfg.pretrain_frames} PT frames)")
    print(f"  report (strip o, ô, ô⁺, ô⁻, m, true mask; curves; numbers): {page}")
    return summary


def common_options(cfg: DemoConfig) -> list[str]:
    """The ``seex`` options both phases of the demo share."""
    return [f"distractors={cfg.distractors}", f"preset={cfg.preset}", f"seed={cfg.seed}",
            f"render={cfg.render}"]


def pretrain_options(cfg: DemoConfig, run_dir: Path) -> list[str]:
    """The demo's ``seex pretrain`` options (``bench/curves.py`` runs the same pre-training)."""
    from seex.envs import PRIMAL_TASKS, domain_of

    return ["agent=seex", f"ablation={cfg.ablation}",
            f"task={PRIMAL_TASKS[domain_of(cfg.task)]}", f"frames={cfg.pretrain_frames}",
            f"snapshots=[{cfg.pretrain_frames}]", f"train.train_every={cfg.train_every}",
            *([f"train.seed_frames={cfg.seed_frames}"] if cfg.seed_frames else []),
            f"train.media_every={max(cfg.pretrain_frames // 2, 1)}", f"run_dir={run_dir}",
            *common_options(cfg)]


def preset_train(preset: str) -> dict:
    """The resolved ``train`` options of ``seex pretrain preset=<preset>`` (the defaults with
    the preset's values on top)."""
    from omegaconf import OmegaConf

    from seex.run.hydra_app import compose

    return OmegaConf.to_container(compose("pretrain", [f"preset={preset}"]).train)


def _updates(cfg: DemoConfig) -> tuple[int, int]:
    """The pre-training's and the fine-tuning's updates."""
    train = preset_train(cfg.preset)
    seed_frames = cfg.seed_frames or int(train["seed_frames"])
    pretrain = max(cfg.pretrain_frames - seed_frames, 0) // cfg.train_every
    finetune = (max(cfg.finetune_frames - cfg.finetune_seed_frames, 0)
                // int(train["train_every"]))
    return pretrain, finetune


def _expect_all(cfg: DemoConfig, finetune_updates: int, expected) -> None:
    """Print the whole demo's expected time from the pre-training's first measured updates:
    fine-tuning's updates are counted at pre-training's speed (they cost a little less: no
    heads), the evaluation and separation episodes as 1000 frames each (a URLB episode) at the
    measured frame speed."""
    from seex.run.estimate import minutes

    if expected.phase != "pretrain":
        return
    finetune = (finetune_updates * expected.update_seconds
                + cfg.finetune_frames * expected.frame_seconds)
    analysis = 1000 * (cfg.eval_episodes + cfg.separation_episodes) * expected.frame_seconds
    total = expected.seconds_left + finetune + analysis
    print(f"seex demo: expect about {minutes(total)} more in all (pre-training "
          f"{minutes(expected.seconds_left)}, fine-tuning about {minutes(finetune)}, evaluation "
          f"and the mask's score about {minutes(analysis)})", flush=True)


def _say(text: str) -> None:
    print(f"\n== {text}", flush=True)
