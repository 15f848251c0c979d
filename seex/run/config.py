"""Typed configuration of the commands (Hydra structured configs).

Every field carries its help text in ``metadata["help"]``; ``seex <command> --help`` prints it.
Defaults are the paper's protocol (docs/architecture.md#protocol); presets
(``seex/configs/preset/*.yaml``) hold only what differs at smaller sizes, and agents
(``seex/configs/agent/*.yaml``) what differs per method.
"""

from __future__ import annotations

from dataclasses import dataclass

from omegaconf import OmegaConf

from seex.agent.config import AgentConfig
from seex.options import opt


def _distractors_folder(distractors: str) -> str:
    """``${distractors_folder:...}`` in ``run_dir``: a distractors value as one folder name."""
    from seex.envs.videos import folder_name

    return folder_name(str(distractors))


OmegaConf.register_new_resolver("distractors_folder", _distractors_folder, replace=True)


@dataclass
class TrainConfig:
    """The schedule of the one training loop (in environment frames = agent steps × repeat)."""

    seed_frames: int = opt(4000, "frames before updates start: random actions in pre-training, "
                                 "the pre-trained actor in fine-tuning")
    train_every: int = opt(10, "frames between two world-model/agent updates")
    log_every: int = opt(1000, "frames between two metric lines in metrics.jsonl")
    checkpoint_every: int = opt(50000, "frames between two resumable checkpoints")
    eval_every: int = opt(10000, "fine-tuning frames between two evaluations")
    eval_episodes: int = opt(10, "episodes per evaluation (the actor's mean action)")
    eval_top_k: int = opt(0, "if > 0, also report the mean of the best k evaluation episodes "
                             "(the paper's appendix statistic); never the default score")
    media_every: int = opt(50000, "frames between two reconstruction strips in media/")
    max_episode_frames: int = opt(0, "if > 0, cut episodes to this many frames (debug runs)")
    max_nonfinite: int = opt(10, "updates in a row whose loss or gradient is not finite (each "
                                 "skipped) that stop the run; 0 = never stop")


@dataclass
class LoggerConfig:
    """Where metrics go: metrics.jsonl always, TensorBoard by default, wandb opt-in."""

    tensorboard: bool = opt(True, "write TensorBoard event files to run_dir/tb")
    wandb: bool = opt(False, "also log to Weights & Biases (needs the wandb package: "
                             "pip install 'seex[wandb]')")
    wandb_project: str = opt("seex", "wandb project")
    wandb_entity: str = opt("", "wandb entity (team or user; empty: your default)")
    wandb_group: str = opt("", "wandb group (empty: <phase>/<agent>/<ablation>/<task>, so that "
                               "a grid's seeds share one)")
    progress: bool = opt(True, "show a progress bar on the terminal")


@dataclass
class AugmentConfig:
    """Random-shift augmentation of the world model's images (paper §5.6, Fig. 6a).

    Each sampled sequence gets one shift of up to ``pad`` pixels (replicate padding, DrQ style)
    shared by all its frames: a per-frame shift would show the dynamics motion that is not
    there. The shifted images are both the encoders' input and the reconstruction target.
    The paper applies the augmentation "four times per image"; we read that as four
    independently shifted copies of every sequence (``copies=4``: the batch grows 4×). The
    default, ``copies=1``, shifts each sequence once. Evaluation and acting never see shifts.
    """

    pretrain: bool = opt(False, "shift images in pre-training updates (pDA)")
    finetune: bool = opt(False, "shift images in fine-tuning updates (fDA)")
    pad: int = opt(4, "maximum shift in pixels (replicate padding)")
    copies: int = opt(1, "independently shifted copies of each sampled sequence (paper: 4)")


@dataclass
class ReplayConfig:
    """What the replay keeps in memory (every finished episode is also on disk in replay/)."""

    capacity: int = opt(0, "steps kept in memory (steps = frames / action repeat, plus one per "
                           "episode); the oldest whole episodes leave memory first (FIFO), "
                           "their files stay; 0 = every step of the run")


@dataclass
class CommonConfig:
    """Options every training command has."""

    seed: int = opt(0, "random seed (agent, replay sampling, environment episodes)")
    device: str = opt("auto", "torch device: auto | cpu | cuda | cuda:N")
    render: str = opt("paper", "MuJoCo render quality: paper (shadows, anti-aliasing) | fast")
    boundary: str = opt("", "the toy tasks' walls: clip | reflect (empty: clip; in fine-tuning, "
                            "the pre-training run's)")
    envs: int = opt(1, "environment workers: 1 = in this process; N > 1 = N processes that "
                       "step in parallel while the agent trains")
    preset_name: str = opt("paper", "name of the preset in use (set by preset=..., recorded)")
    ablation_name: str = opt("none", "name of the ablation in use (set by ablation=..., recorded)")
    debug: bool = opt(False, "show full tracebacks instead of one-line errors")
    train: TrainConfig = opt(TrainConfig(), "training schedule")
    augment: AugmentConfig = opt(AugmentConfig(), "random-shift data augmentation")
    replay: ReplayConfig = opt(ReplayConfig(), "the replay's memory")
    logger: LoggerConfig = opt(LoggerConfig(), "logging outputs")


@dataclass
class PretrainConfig(CommonConfig):
    """``seex pretrain``: reward-free pre-training with snapshots."""

    task: str = opt("walker_stand", "environment task (its reward is never shown to intrinsic "
                                    "agents); `seex tasks` lists them")
    distractors: str = opt("driving", "video distractors: none | driving | random | a folder")
    frames: int = opt(2_000_000, "pre-training frames")
    snapshots: list[int] = opt([100_000, 500_000, 1_000_000, 2_000_000],
                               "frames at which snapshots are written (plus one at the end)")
    reward: str = opt("intrinsic", "what behaviour maximises: intrinsic | extrinsic | none "
                                   "(none = random actions throughout)")
    run_dir: str = opt("runs/pretrain/${agent.name}/${task}/${distractors_folder:${distractors}}/"
                       "${preset_name}-${ablation_name}-f${frames}-s${seed}", "run directory")
    agent: AgentConfig = opt(AgentConfig(), "the agent: world model, behaviour, intrinsic reward")


@dataclass
class FinetuneConfig(CommonConfig):
    """``seex finetune``: fine-tune a pre-training snapshot on a task with its reward."""

    snapshot: str = opt("???", "path to a pre-training snapshot (run_dir/snapshots/*.pt)")
    seed: int = opt(-1, "random seed (-1: the pre-training run's seed)")
    task: str = opt("???", "task to fine-tune on; `seex tasks` lists them")
    distractors: str = opt("", "video distractors (empty: those of the pre-training run)")
    frames: int = opt(100_000, "fine-tuning frames")
    transfer_critic: bool = opt(False, "also copy the pre-trained critic (off in the protocol)")
    run_dir: str = opt("", "run directory (empty: <pre-training run>/finetune/<task>-f<snapshot "
                           "frame>-s<seed>, inside the run that holds the snapshot)")
    agent: AgentConfig = opt(AgentConfig(), "read from the snapshot's run; agent.* overrides given "
                                            "here apply on top (e.g. learning rates)")


@dataclass
class EvalConfig:
    """``seex eval``: evaluate a snapshot (pre-training or fine-tuning) on a task."""

    snapshot: str = opt("???", "path to a snapshot .pt file")
    task: str = opt("", "task (empty: the snapshot's task)")
    distractors: str = opt("", "video distractors (empty: the snapshot's)")
    episodes: int = opt(10, "evaluation episodes")
    top_k: int = opt(0, "if > 0, also report the mean of the best k episodes")
    seed: int = opt(1000, "seed of the evaluation episodes")
    render: str = opt("", "render quality (empty: the snapshot's)")
    device: str = opt("auto", "torch device")
    out: str = opt("", "write the result as JSON here (empty: print only)")
    debug: bool = opt(False, "show full tracebacks")


SCHEMAS: dict[str, type] = {
    "pretrain": PretrainConfig,
    "finetune": FinetuneConfig,
    "eval": EvalConfig,
}
