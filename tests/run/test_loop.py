"""The one training loop, driven with a fake agent on toy_reach (fast, no torch model)."""

import json
import os
import signal

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from seex.envs import make_env
from seex.errors import SeexError, Stopped
from seex.replay import Replay
from seex.run import checkpoint, loop
from seex.run.logger import Logger, read_metrics
from seex.run.workers import EnvPool, EnvSpec


class FakeAgent:
    """Records what the loop asks of an agent; acts with a constant action."""

    def __init__(self):
        self.trained, self.rewards, self.weight = 0, [], torch.zeros(3)

    def act(self, obs, state, mode):
        assert obs["image"].shape == (1, 64, 64, 3) and obs["image"].dtype == np.uint8
        return np.full((1, 2), 0.5, np.float32), (state or 0) + 1

    def update(self, batch, reward, world_model_only=False):
        assert batch["image"].shape[:2] == (4, 8)
        self.trained += 1
        self.rewards.append(reward)
        self.weight += 1
        return {"wm/loss": float(self.trained)}

    def reconstruct(self, batch):
        image = batch["image"][0].numpy()
        return {"obs": image, "recon": image}

    def state_dict(self):
        return {"behavior.actor.w": self.weight.clone(), "optim.actor": {"step": self.trained}}

    def load_state_dict(self, state):
        self.weight = state["behavior.actor.w"].clone()
        self.trained = state["optim.actor"]["step"]


def _run(tmp_path, position=None, **train):
    cfg = OmegaConf.create({
        "seed": 0, "task": "toy_reach", "agent": {"batch_size": 4, "batch_length": 8},
        "train": {"seed_frames": 60, "train_every": 5, "log_every": 50, "checkpoint_every": 100,
                  "eval_every": 100, "eval_episodes": 2, "eval_top_k": 0, "media_every": 150,
                  "max_episode_frames": 0, **train}})
    def build(spec):
        return make_env("toy_reach", distractors="none", seed=spec.seed, episode_steps=40)

    env = EnvPool([EnvSpec("toy_reach", "none", 0, "fast")], build=build)
    eval_env = build(EnvSpec("toy_reach", "none", 1, "fast"))
    return loop.Run(cfg=cfg, run_dir=tmp_path, agent=FakeAgent(), env=env, eval_env=eval_env,
                    replay=Replay(tmp_path / "replay", length=8, seed=0),
                    logger=Logger(tmp_path, tensorboard=False, position=position),
                    action_repeat=1,
                    rng=np.random.default_rng(0),
                    snapshot_data=lambda: {"config": "{}", "kind": "pretrain"})


def test_every_fires_once_per_crossed_multiple():
    every = loop.Every(10)
    assert [f for f in range(0, 45, 2) if every(f)] == [10, 20, 30, 40]
    assert not any(loop.Every(0)(f) for f in range(100))
    resumed = loop.Every(10, start=20)
    assert not resumed(20) and resumed(30)


def test_pretrain_phase_schedule(tmp_path):
    run = _run(tmp_path)
    phase = loop.Phase("pretrain", frames=200, reward="intrinsic", seed_policy="random",
                       snapshots=[100])
    loop.train(run, phase)
    assert run.counters.frame == 200 and run.counters.episode == 5
    assert run.replay.episodes == 5 and run.replay.steps == 5 * 41
    # updates every 5 frames after the 60 seed frames, once an episode is stored (frame 40)
    assert run.agent.trained == len(range(65, 201, 5)) == run.counters.updates
    assert set(run.agent.rewards) == {"intrinsic"}
    assert sorted(p.name for p in (tmp_path / "snapshots").iterdir()) == [
        "snapshot_100.pt", "snapshot_200.pt"]
    snap = checkpoint.load(tmp_path / "snapshots" / "snapshot_100.pt")
    assert "optim.actor" not in snap["agent"] and snap["kind"] == "pretrain"
    # a checkpoint is written at the first episode end after each 100 frames, but not at the
    # end of the run (its snapshot and result files mark it finished)
    assert [p.name for p in checkpoint.checkpoints(tmp_path / "checkpoints")] == ["ckpt_120.pt"]
    run.logger.close()
    lines = read_metrics(tmp_path)
    frames = [line["frame"] for line in lines if "perf/fps" in line]
    assert frames == [50, 100, 150, 200]
    returns = [line["episode/return"] for line in lines if "episode/return" in line]
    assert len(returns) == 5 and all(r >= 0 for r in returns)
    assert list((tmp_path / "media").glob("pretrain_*.png"))


class PrewarmedAgent(FakeAgent):
    """A fake agent that pre-trains on three replay batches before its first update."""

    def __init__(self):
        super().__init__()
        self.prewarmed = []  # the updates done when prewarm was called

    def prewarm(self, sample):
        for _ in range(3):
            assert sample()["image"].shape[:2] == (4, 8)
        self.prewarmed.append(self.trained)
        return {"wm/contingency_prewarm": 0.5}


def test_the_agent_prewarms_once_on_the_seed_frames_before_its_first_update(tmp_path):
    run = _run(tmp_path)
    run.agent = PrewarmedAgent()
    loop.train(run, loop.Phase("pretrain", frames=120, reward="intrinsic",
                               seed_policy="random"))
    assert run.agent.prewarmed == [0] and run.agent.trained > 1
    run.logger.close()
    lines = [line for line in read_metrics(tmp_path) if "pretrain/wm/loss" in line]
    assert lines[0]["pretrain/wm/contingency_prewarm"] == 0.5  # in the first window's means


def test_finetune_phase_evaluates_and_uses_the_agent_from_the_start(tmp_path):
    run = _run(tmp_path)
    phase = loop.Phase("finetune", frames=200, reward="extrinsic", seed_policy="agent",
                       evaluate=True)
    calls = []
    original = run.agent.act
    run.agent.act = lambda obs, state, mode: calls.append(mode) or original(obs, state, mode)
    loop.train(run, phase)
    assert "eval" in calls and calls[0] == "train"  # no random seed phase in fine-tuning
    evaluations = [json.loads(x) for x in (tmp_path / "eval.jsonl").read_text().splitlines()]
    assert [e["frame"] for e in evaluations] == [100, 200]
    for e in evaluations:
        assert e["normalized_score"] == pytest.approx(e["return_mean"] / loop.EXPERT_SCORES[
            "toy_reach"])


def test_checkpoint_restore_continues_counters_and_rng(tmp_path):
    run = _run(tmp_path)
    phase = loop.Phase("pretrain", frames=130, reward="intrinsic", seed_policy="random")
    loop.train(run, phase)
    data = checkpoint.latest_checkpoint(tmp_path / "checkpoints")
    assert data["counters"]["frame"] == 120 and data["replay"]["episodes"] == 3
    fresh = _run(tmp_path / "again")
    fresh.replay = Replay(tmp_path / "replay", length=8)
    loop.restore(fresh, data)
    assert fresh.counters.frame == 120 and fresh.replay.episodes == 3
    assert torch.equal(fresh.agent.weight, data["agent"]["behavior.actor.w"])


def test_score_normalises_by_the_expert_and_reports_top_k():
    out = loop.score([10.0, 30.0, 20.0], "walker_walk", top_k=2)
    assert out["return_mean"] == 20.0
    assert out["normalized_score"] == pytest.approx(20.0 / 971.0)
    assert out["return_top2_mean"] == 25.0


class SkillAgent(FakeAgent):
    """Asks the loop to keep a per-step skill in replay (as DIAYN/APS do)."""

    def act(self, obs, state, mode):
        action, _ = super().act(obs, None, mode)
        return action, {"replay": {"skill": np.asarray([[0.0, 1.0]], np.float32)}}

    def random_extras(self, size):
        return {"skill": np.tile(np.asarray([[1.0, 0.0]], np.float32), (size, 1))}


def test_agent_extras_are_stored_with_each_step(tmp_path):
    run = _run(tmp_path)
    run.agent = SkillAgent()
    phase = loop.Phase("pretrain", frames=80, reward="intrinsic", seed_policy="random")
    run.cfg.train.seed_frames = 40  # the first episode acts randomly, the second with the agent
    loop.train(run, phase)
    first, second = run.replay.episode(0)["skill"], run.replay.episode(1)["skill"]
    assert first.shape == (41, 2) and (first[0] == 0).all()  # nothing chose o_0's action
    assert (first[1:] == [1.0, 0.0]).all() and (second[1:] == [0.0, 1.0]).all()


class SaturatedAgent(FakeAgent):
    """Acts with one component at the bound and one inside it."""

    def act(self, obs, state, mode):
        return np.asarray([[1.0, -0.2]], np.float32), state


def test_metrics_lines_hold_window_means_and_the_actions_after_the_seed_frames(tmp_path):
    run = _run(tmp_path)
    run.agent = SaturatedAgent()
    phase = loop.Phase("pretrain", frames=150, reward="intrinsic", seed_policy="random")
    loop.train(run, phase)
    run.logger.close()
    lines = {line["frame"]: line for line in read_metrics(tmp_path) if "perf/fps" in line}
    assert "pretrain/wm/loss" not in lines[50] and "pretrain/action/mean_abs" not in lines[50]
    # updates 1 ... 8 happen at frames 65 ... 100, updates 9 ... 18 at 105 ... 150; the fake's
    # metric is the update's number
    assert lines[100]["pretrain/wm/loss"] == pytest.approx(4.5)
    assert lines[150]["pretrain/wm/loss"] == pytest.approx(13.5)
    for frame in (100, 150):  # the agent's actions only: random ones before frame 60
        assert lines[frame]["pretrain/action/mean_abs"] == pytest.approx(0.6)
        assert lines[frame]["pretrain/action/saturated"] == 0.5


def test_window_weighs_each_value():
    window = loop.Window()
    window.add({"a": 1.0, "b": 4.0})
    window.add({"a": 4.0}, weight=3.0)
    assert window.means() == {"a": pytest.approx(13.0 / 4.0), "b": 4.0}
    assert window.means() == {}


def _signal_during_update(run, number: int, frame: int) -> None:
    """Send ``number`` to this process while the agent updates at ``frame``."""
    update = run.agent.update

    def signalled(batch, reward, world_model_only=False):
        if run.counters.frame == frame:
            os.kill(os.getpid(), number)
        return update(batch, reward, world_model_only)

    run.agent.update = signalled


def test_sigterm_checkpoints_at_once_and_the_resumed_run_misses_no_frame(tmp_path, capsys):
    phase = loop.Phase("pretrain", frames=300, reward="intrinsic", seed_policy="random")
    run = _run(tmp_path)
    _signal_during_update(run, signal.SIGTERM, frame=130)  # mid-episode (episodes: 40 frames)
    with pytest.raises(Stopped, match=r"^stopped by SIGTERM at frame 130; rerun the same "
                                      r"command to resume$") as stopped:
        loop.train(run, phase)
    assert stopped.value.status == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored
    run.logger.close()
    data = checkpoint.latest_checkpoint(tmp_path / "checkpoints")
    assert data["counters"]["frame"] == 130 and data["counters"]["updates"] == 14  # 65..130
    assert data["replay"]["episodes"] == 3  # the episode in flight is collected again
    # a damaged episode file is set aside on resume, and the run goes on without it
    third = tmp_path / "replay" / "000002-41.npz"
    third.write_bytes(third.read_bytes()[:1000])
    again = _run(tmp_path, position=data["logger"]["position"])
    loop.restore(again, data)
    assert "set aside as 000002-41.npz.damaged" in capsys.readouterr().err
    assert again.replay.episodes == 2 and again.replay.next_index == 3
    loop.train(again, phase)
    again.logger.close()
    assert again.counters.frame == 300 and (tmp_path / "replay" / "000003-41.npz").is_file()
    frames = [line["frame"] for line in read_metrics(tmp_path) if "perf/fps" in line]
    assert frames == list(range(50, 301, 50))  # no frame twice, none missing


def test_a_signal_someone_else_handles_is_handed_on_after_the_checkpoint(tmp_path):
    """As submitit's preemption signal: seex checkpoints first, then calls submitit's handler
    (which requeues the job and exits; this one lets the run go on)."""
    seen = []

    def requeue(number, frame):
        seen.append((number, [p.name for p in checkpoint.checkpoints(tmp_path / "checkpoints")]))

    previous = signal.signal(signal.SIGUSR2, requeue)
    try:
        run = _run(tmp_path)
        _signal_during_update(run, signal.SIGUSR2, frame=130)
        loop.train(run, loop.Phase("pretrain", frames=200, reward="intrinsic",
                                   seed_policy="random"))
        assert signal.getsignal(signal.SIGUSR2) is requeue
    finally:
        signal.signal(signal.SIGUSR2, previous)
    assert seen == [(signal.SIGUSR2, ["ckpt_130.pt", "ckpt_120.pt"])]
    assert run.counters.frame == 200


class OverflowingAgent(torch.nn.Module):
    """A policy whose update moves its first layer's weights by 1e30 (a learning rate far
    too high): they stay finite, but its layer norm's variance overflows, so its action is
    NaN."""

    def __init__(self):
        super().__init__()
        self.encoder, self.norm = torch.nn.Linear(3, 4), torch.nn.LayerNorm(4)
        self.head = torch.nn.Linear(4, 2)

    def act(self, obs, state, mode):
        x = torch.as_tensor(obs["image"][:, 0, 0], dtype=torch.float32) / 255 + 1
        return torch.tanh(self.head(self.norm(self.encoder(x)))).detach().numpy(), state

    def update(self, batch, reward, world_model_only=False):
        with torch.no_grad():
            self.encoder.weight.add_(1e30)
        return {"wm/loss": 1.5}


def test_an_action_that_is_not_finite_never_reaches_the_environment(tmp_path):
    run = _run(tmp_path)
    run.agent = OverflowingAgent()
    phase = loop.Phase("pretrain", frames=200, reward="intrinsic", seed_policy="random")
    message = (r"^the model diverged at frame 65: the agent's action is not finite; norm gives "
               r"the first non-finite output of the policy \(from finite inputs\); the largest "
               r"weight is 1e\+30 in encoder \(the losses of the last update: "
               r"pretrain/wm/loss=1\.5\); the run stopped before acting on it, with no "
               r"checkpoint yet and its snapshots as they were; lower the learning rates "
               r"\(agent\.optim\.\*_lr\) or look for corrupted inputs and start a new run_dir$")
    with pytest.raises(SeexError, match=message):  # not the environment's ActionError
        loop.train(run, phase)
    assert run.counters.frame == 65 and run.counters.updates == 1


def test_sigterm_stops_even_where_someone_else_handles_it(tmp_path):
    """In a submitit job SIGTERM has submitit's handler, which only logs: SLURM is ending the job
    (``scontrol requeue``, a preemption, ``scancel``), so seex checkpoints and stops all the
    same instead of training on until SLURM kills it."""
    seen = []
    previous = signal.signal(signal.SIGTERM, lambda number, frame: seen.append(number))
    try:
        run = _run(tmp_path)
        _signal_during_update(run, signal.SIGTERM, frame=130)
        with pytest.raises(Stopped, match="^stopped by SIGTERM at frame 130"):
            loop.train(run, loop.Phase("pretrain", frames=200, reward="intrinsic",
                                       seed_policy="random"))
        run.logger.close()
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert seen == [] and run.counters.frame == 130
    assert checkpoint.latest_checkpoint(tmp_path / "checkpoints")["counters"]["frame"] == 130
