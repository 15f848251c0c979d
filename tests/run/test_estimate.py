"""What a run costs. Time: the loop's estimate of the time left, measured from the updates after
the warm-up one, told once (printed and handed to the listeners), then kept up to date.
Memory: the replay's steps and bytes from the config, allocated once, with or without
``replay.capacity`` (through the real ``seex pretrain`` at the debug preset)."""

import json
import os
import signal

import pytest
from omegaconf import OmegaConf

from seex.cli import main
from seex.envs.registry import STEPPING
from seex.replay import Replay
from seex.run import estimate, loop
from seex.run.logger import read_metrics


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_estimate_measures_after_the_warm_up_update_and_tells_once(monkeypatch, capsys):
    clock = Clock()
    monkeypatch.setattr(estimate.time, "perf_counter", clock)
    told = []
    est = estimate.Estimator("pretrain", frames=2000, train_every=10)
    frame, updates, spent = 1000, 0, 0.0
    est.observe(frame, updates, spent)  # seeding: no updates yet
    with estimate.listen(told.append):
        # the warm-up update takes 9 s; then each step: 10 frames (1 s of env) and one 2 s update
        frame, updates, spent, clock.now = 1010, 1, 9.0, clock.now + 10.0
        est.observe(frame, updates, spent)
        for _ in range(estimate.MEASURED_UPDATES):
            frame, updates, spent, clock.now = frame + 10, updates + 1, spent + 2.0, \
                clock.now + 3.0
            est.observe(frame, updates, spent)
        for _ in range(3):
            frame, updates, spent, clock.now = frame + 10, updates + 1, spent + 2.0, \
                clock.now + 3.0
            est.observe(frame, updates, spent)
    assert len(told) == 1  # told once, with the first estimate
    first = told[0]
    assert first.update_seconds == pytest.approx(2.0)
    assert first.frame_seconds == pytest.approx(0.1)
    assert first.frames_left == 2000 - 1060 and first.updates_left == 94
    assert first.seconds_left == pytest.approx(94 * 2.0 + 940 * 0.1)
    assert est.expected.frames_left == 2000 - 1090  # kept up to date after that
    assert est.postfix() == estimate.minutes(est.expected.seconds_left)
    assert "2.00 s per update" in capsys.readouterr().err
    est.observe(frame + 10, updates + 1, spent + 2.0)
    assert len(told) == 1  # the listener left with its context


def test_minutes_reads_for_a_person():
    assert estimate.minutes(40) == "40 s"
    assert estimate.minutes(35 * 60 + 10) == "35 min"


# ------------------------------------------------------------------------------- memory
TOY = ["pretrain", "task=toy_reach", "distractors=driving", "preset=debug",
       "logger.progress=false", "logger.tensorboard=false"]


def test_run_steps_counts_every_finished_episode_and_its_first_step():
    walker, toy = STEPPING["walker"], STEPPING["toy"]
    assert estimate.run_steps(2_000_000, walker) == 1_002_000  # 2000 episodes of 500 + 1
    assert estimate.run_steps(2_000_998, walker) == 1_002_000  # the last one unfinished
    assert estimate.run_steps(300, toy) == 303
    assert estimate.run_steps(300, toy, envs=2) == 202  # 150 steps each: one episode each
    assert estimate.run_steps(300, toy, max_episode_frames=30) == 310  # ten of 30 + 1
    assert estimate.run_steps(99, toy) == 0


def _header(run_dir):
    return read_metrics(run_dir)[0]["replay"]


def test_the_replay_is_allocated_once_for_what_the_run_stores(tmp_path, capsys):
    """The estimate (the first line, the metrics header) is what the replay allocates and what
    the run stores: 3 episodes of toy_reach (100 steps + the first observation)."""
    run_dir = tmp_path / "run"
    assert main([*TOY, "agent=seex", "frames=300", f"run_dir={run_dir}"]) == 0
    header = _header(run_dir)
    assert header["steps"] == header["run_steps"] == 303
    assert header["bytes"] == 303 * (64 * 64 * 3 + 2 * 4 + 4 + 1 + 1)
    done = json.loads((run_dir / "done.json").read_text())
    assert done["replay"] == {"steps": 303, "bytes": header["bytes"]}
    line = "seex pretrain: replay 3.7 MB in memory, allocated once (303 steps x 12302 bytes: "
    assert line + "image, action, reward, is_first, is_terminal); " in capsys.readouterr().err


def test_skill_agents_count_their_skill_in_every_step(tmp_path):
    run_dir = tmp_path / "run"
    assert main([*TOY, "agent=diayn", "frames=200", "train.seed_frames=200",
                 f"run_dir={run_dir}"]) == 0
    skills = OmegaConf.load(run_dir / "config.yaml").agent.intrinsic.skills
    step = 64 * 64 * 3 + 2 * 4 + 4 + 1 + 1 + skills * 4
    assert _header(run_dir)["bytes"] == 202 * step
    assert json.loads((run_dir / "done.json").read_text())["replay"]["bytes"] == 202 * step


def test_a_capacity_keeps_the_newest_episodes_and_a_resumed_run_reloads_only_those(
        tmp_path, monkeypatch, capsys):
    """replay.capacity=202 holds two toy episodes; stopped at frame 350 (three finished), the
    resumed run loads the newest two of the three files, the uninterrupted run's memory."""
    run_dir = tmp_path / "run"
    args = [*TOY, "agent=seex", "frames=500", "replay.capacity=202", f"run_dir={run_dir}"]
    update = loop._update

    def stop_at_350(run, phase):
        if run.counters.frame == 350:
            os.kill(os.getpid(), signal.SIGTERM)
        return update(run, phase)

    monkeypatch.setattr(loop, "_update", stop_at_350)
    assert main(args) == 128 + signal.SIGTERM
    monkeypatch.setattr(loop, "_update", update)
    loaded = []
    load = Replay._load_directory

    def recorded(replay):
        load(replay)
        loaded.append((replay.steps, replay.evicted, replay.next_index))

    monkeypatch.setattr(Replay, "_load_directory", recorded)
    assert main(args) == 0
    assert "resuming" in capsys.readouterr().err
    assert loaded == [(202, 1, 3)]  # episodes 1 and 2 of the files 0, 1, 2
    assert _header(run_dir) == {**_header(run_dir), "steps": 202, "run_steps": 505}
    done = json.loads((run_dir / "done.json").read_text())
    # the episode in flight at frame 350 is collected again from there: one ends at 450, the
    # next would at 550
    assert done["episodes"] == 4 and done["replay"]["steps"] == 202
    assert len(list((run_dir / "replay").glob("*.npz"))) == 4  # every episode on disk


def test_a_time_limit_that_cannot_hold_the_run_is_one_warning_line():
    left = estimate.Expected("pretrain", update_seconds=1.0, frame_seconds=0.0,
                             updates_left=36_000, frames_left=360_000)  # 10 h to go
    # 2 h per job, 4 requeues left, 30 min spent: 9.5 h at most
    line = estimate.time_limit_warning(left, limit_min=120, requeues=4, elapsed=1800)
    assert line == ("seex pretrain: warning: about 600 min to go, but a time limit of 120 min "
                    "per job with 4 requeues left holds about 570 min: the run cannot finish; "
                    "give a longer timeout_min= or a larger max_num_timeout= (seex sweep run)")
    assert estimate.time_limit_warning(left, limit_min=120, requeues=5, elapsed=1800) is None


def test_a_submitit_job_holds_its_estimate_against_its_launchers_time_limit(capsys,
                                                                            monkeypatch):
    """What each job of a Hydra multirun listens with: the launcher's timeout_min and
    max_num_timeout less the restarts SLURM counted."""
    from seex.run.hydra_app import _time_limit_check

    left = estimate.Expected("finetune", 1.0, 0.0, updates_left=7200, frames_left=0)  # 2 h
    monkeypatch.setenv("SLURM_RESTART_COUNT", "2")
    _time_limit_check({"timeout_min": 30, "max_num_timeout": 4})(left)  # 3 x 30 min left
    assert capsys.readouterr().err.startswith("seex finetune: warning: about 120 min to go, "
                                              "but a time limit of 30 min per job with 2 ")
    _time_limit_check({"timeout_min": 30, "max_num_timeout": 6})(left)  # 5 x 30 min
    _time_limit_check({})(left)  # the basic launcher: no time limit
    assert capsys.readouterr().err == ""
