"""The loop's estimate of the time left: measured from the updates after the warm-up one, told
once (printed and handed to the listeners), then kept up to date."""

import pytest

from seex.run import estimate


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
