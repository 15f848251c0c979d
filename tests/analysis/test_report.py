"""``seex report`` on synthetic run directories written here: hand-computed tables, numbers
traceable to their run directories, unfinished and broken runs listed, a browsable page."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from seex.cli import main

#: Final scores of the synthetic runs: method → task → one per seed.
SCORES = {"seex": {"walker_stand": [0.8, 0.9, 1.0], "walker_walk": [0.5, 0.6, 0.7]},
          "plan2explore": {"walker_stand": [0.2, 0.3, 0.4], "walker_walk": [0.1, 0.2, 0.3]}}


def fake_run(root: Path, agent: str, task: str, seed: int, score: float,
             pretrain_frames: int = 2_000_000, top30: float | None = None,
             strip: bool = False) -> Path:
    """A finished fine-tuning run directory: config.yaml, eval.jsonl (2 evaluations),
    result.json and, optionally, a 5-row reconstruction strip in media/."""
    run_dir = root / agent / f"{task}-f{pretrain_frames}-s{seed}"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yaml").write_text(f"seed: {seed}\ntask: {task}\nsnapshot: x.pt\n"
                                         f"agent:\n  name: {agent}\n")
    last = {"frame": 20000, "normalized_score": score}
    if top30 is not None:
        last["normalized_top30"] = top30
    lines = [{"frame": 10000, "normalized_score": score / 2}, last]
    (run_dir / "eval.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    (run_dir / "result.json").write_text(json.dumps({
        "agent": agent, "task": task, "distractors": "driving", "seed": seed,
        "pretrain_frames": pretrain_frames, "finetune_frames": 20000,
        "normalized_score": score, "snapshot": str(root / "none" / "snapshots" / "x.pt")}))
    if strip:
        (run_dir / "media").mkdir()
        pixels = np.random.default_rng(seed).integers(0, 255, (5 * 66 - 2, 10 * 66 - 2, 3))
        Image.fromarray(pixels.astype(np.uint8)).save(run_dir / "media" / "finetune_0002.png")
    return run_dir


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, Path, dict]:
    root = tmp_path_factory.mktemp("report") / "runs"
    for agent, tasks in SCORES.items():
        for task, scores in tasks.items():
            for seed, score in enumerate(scores):
                fake_run(root, agent, task, seed, score, strip=(agent, seed) == ("seex", 0))
    failed = root / "seex" / "walker_run-s0"
    failed.mkdir(parents=True)
    (failed / "config.yaml").write_text("seed: 0\nsnapshot: x.pt\n")
    (failed / "error.txt").write_text("RuntimeError: boom\n")
    (root / "seex" / "walker_flip-s0").mkdir()
    (root / "seex" / "walker_flip-s0" / "config.yaml").write_text("seed: 0\nsnapshot: x.pt\n")
    broken = root / "plan2explore" / "walker_run-s1"
    broken.mkdir()
    (broken / "config.yaml").write_text("seed: 1\nsnapshot: x.pt\n")
    (broken / "result.json").write_text("{not json")
    (root / "separation.json").write_text(json.dumps({
        "snapshot": "s.pt", "task": "walker_stand", "policy": "agent", "episodes": 2,
        "mask_iou": 0.4213, "soft_iou": 0.4, "agent_area": 0.06, "mask_area": 0.1}))
    (root / "unrelated.json").write_text(json.dumps({"foo": 1}))
    (root / "damaged.json").write_text("{")
    out = root.parent / "report"
    assert main(["report", f"runs={root}/**/result.json", f"out={out}", "reps=500"]) == 0
    return root, out, json.loads((out / "summary.json").read_text())


def test_task_table_by_hand(report):
    _, _, summary = report
    stand = summary["tasks"]["walker_stand"]["seex"]
    assert stand["mean"] == pytest.approx(0.9) and stand["n"] == 3
    assert stand["stderr"] == pytest.approx(0.1 / math.sqrt(3))  # std(ddof=1) = 0.1
    assert stand["seeds"] == [0, 1, 2]
    assert summary["tasks"]["walker_walk"]["plan2explore"]["mean"] == pytest.approx(0.2)
    assert summary["methods"] == ["seex", "plan2explore"]  # SeeX first


def test_domain_table_by_hand(report):
    _, _, summary = report
    seex = summary["domains"]["walker"]["seex"]
    assert seex["mean"] == pytest.approx(0.75)  # (0.9 + 0.6) / 2
    assert seex["stderr"] == pytest.approx(math.sqrt(2 * (0.1 / math.sqrt(3)) ** 2) / 2)
    # pooled 0.5 ... 1.0 (6 runs): drop one per end → mean(0.6, 0.7, 0.8, 0.9)
    assert seex["iqm"]["point"] == pytest.approx(0.75)
    assert seex["iqm"]["low"] <= 0.75 <= seex["iqm"]["high"]
    assert seex["mean_ci"]["point"] == pytest.approx(0.75)
    assert seex["tasks"] == ["walker_stand", "walker_walk"] and seex["n"] == 6


def test_probability_of_improvement_of_separated_methods(report):
    _, _, summary = report
    pairs = {(p["x"], p["y"]): p for p in summary["improvement"]["walker"]}
    assert set(pairs) == {("seex", "plan2explore"), ("plan2explore", "seex")}
    assert (pairs[("seex", "plan2explore")]["point"], pairs[("seex", "plan2explore")]["low"]) \
        == (1.0, 1.0)
    assert pairs[("plan2explore", "seex")]["point"] == 0.0
    assert pairs[("seex", "plan2explore")]["tasks"] == ["walker_stand", "walker_walk"]


def test_learning_curves_from_eval_jsonl(report):
    _, _, summary = report
    curve = summary["curves"]["walker_stand"]["seex"]
    assert curve["frames"] == [10000, 20000] and curve["n"] == [3, 3]
    assert curve["mean"] == pytest.approx([0.45, 0.9])
    assert curve["std"][1] == pytest.approx(0.1)


def test_every_number_traces_back_to_its_run_directories(report):
    root, _, summary = report
    for task, methods in summary["tasks"].items():
        for method, entry in methods.items():
            scores = [json.loads((Path(d) / "result.json").read_text())["normalized_score"]
                      for d in entry["runs"]]
            assert all(Path(d).is_relative_to(root) for d in entry["runs"])
            assert np.mean(scores) == pytest.approx(entry["mean"]), (task, method)
    listed = {r["run_dir"] for r in summary["runs"]}
    assert len(listed) == 12
    for domain in summary["domains"].values():
        for entry in domain.values():
            assert set(entry["runs"]) <= listed


def test_failed_stopped_and_broken_runs_are_listed(report):
    root, out, summary = report
    states = {Path(p["run_dir"]).name: (p["state"], p["detail"]) for p in summary["not_done"]}
    assert states["walker_run-s0"] == ("failed", "RuntimeError: boom")
    assert states["walker_flip-s0"][0] == "stopped"
    (skipped,) = summary["skipped"]
    assert skipped["path"].endswith("walker_run-s1/result.json") and "JSON" in skipped["reason"]
    html = (out / "index.html").read_text()
    for name in ("walker_run-s0", "walker_flip-s0", "walker_run-s1", "RuntimeError: boom"):
        assert name in html


def test_index_html_is_a_valid_page_whose_images_open_and_tables_name_their_statistic(
        report, report_page):
    _, out, summary = report
    page = report_page(out)  # balanced tags, images exist and open, captions name statistics
    sources = [link for kind, link in page.links if kind == "img"]
    assert len(sources) >= 5  # bars, curves, IQM, improvement, one strip
    figures = [f["file"] for section in summary["figures"].values() for f in section]
    assert figures and all(f in sources for f in figures)
    captions = [t["caption"] for t in page.tables]
    assert len(captions) >= 6
    assert any("mean ± s.e. over runs" in c for c in captions)
    assert any("stratified-bootstrap" in c for c in captions)


def test_the_page_check_finds_what_a_user_would_meet(tmp_path, report_page_problems):
    """The check above on broken pages: each fault is reported."""
    page_problems = report_page_problems
    Image.new("RGB", (4, 4)).save(tmp_path / "ok.png")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    good = ('<!DOCTYPE html><html><head><title>t</title></head><body>'
            '<table><caption>mean ± s.e.</caption><tr><td>0.5</td></tr></table>'
            '<img src="ok.png" alt="ok"></body></html>')
    (tmp_path / "index.html").write_text(good)
    assert page_problems(tmp_path)[0] == []
    faults = {
        "</div> closes <span>": good.replace("<body>", "<body><div><span></div></span>"),
        "unclosed elements": good.replace("</html>", ""),
        "no such file": good.replace("ok.png", "missing.png"),
        "does not open": good.replace("ok.png", "broken.png"),
        "not relative": good.replace("ok.png", "/abs/ok.png"),
        "without alt": good.replace(' alt="ok"', ""),
        "without a <caption> first": good.replace("<caption>mean ± s.e.</caption>", ""),
        "names no statistic": good.replace("mean ± s.e.", "some numbers"),
        "inside <p>": good.replace("<table>", "<p><table>").replace("</table>", "</table></p>"),
        "<title> elements": good.replace("<title>t</title>", ""),
    }
    for fault, html in faults.items():
        (tmp_path / "index.html").write_text(html)
        problems = page_problems(tmp_path)[0]
        assert any(fault in p for p in problems), (fault, problems)


def test_strips_of_seex_runs(report):
    _, out, summary = report
    strips = {Path(s["run_dir"]).name: s for s in summary["strips"]}
    assert len(strips) == 6  # every SeeX run, none of Plan2Explore's
    with_media = [s for s in strips.values() if s["figure"]]
    assert len(with_media) == 2 and all((out / s["raw"]).is_file() for s in with_media)
    assert "4 SeeX runs have no media" in (out / "index.html").read_text()


def test_analysis_files_are_recognised(report):
    _, out, summary = report
    (separation,) = summary["analyses"]["separation"]
    assert separation["mask_iou"] == 0.4213 and separation["file"].endswith("separation.json")
    (unreadable,) = summary["analyses"]["unreadable"]
    assert unreadable["file"].endswith("damaged.json")
    assert "0.421" in (out / "index.html").read_text()


def test_runs_of_other_pretraining_budgets_are_separate_methods(tmp_path):
    root = tmp_path / "runs"
    for frames, scores in ((100_000, [0.2, 0.4]), (500_000, [0.6, 0.8])):
        for seed, score in enumerate(scores):
            fake_run(root, "seex", "walker_walk", seed, score, pretrain_frames=frames)
    assert main(["report", f"runs={root}/**/result.json", f"out={tmp_path / 'r'}",
                 "reps=100"]) == 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["methods"] == ["seex · pretrain_frames=100000",
                                  "seex · pretrain_frames=500000"]
    series = summary["pretrain"]["walker_walk"]["seex"]
    assert series["frames"] == [100_000, 500_000] and series["mean"] == pytest.approx([0.3, 0.7])
    assert (tmp_path / "r" / "figures" / "pretrain_frames.png").is_file()



def test_behaviour_curves_from_the_pretraining_runs_metrics(tmp_path, report_page):
    """Two SeeX seeds, each fine-tuned on two tasks from its own pre-training run, and a
    Dreamer run whose pre-training logged only the collected actions."""
    root = tmp_path / "runs"
    for agent, seed, std in (("seex", 0, 1.0), ("seex", 1, 0.5), ("dreamer", 0, None)):
        pretrain = root / agent / f"pt{seed}"
        pretrain.mkdir(parents=True)
        lines = [{"frame": frame, "pretrain/action/saturated": 0.1 * seed, "perf/fps": 9.0,
                  **({"pretrain/actor/std": std * frame / 100} if std else {})}
                 for frame in (100, 200)]
        (pretrain / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
        for task in ("walker_stand", "walker_walk"):  # one pre-training run, counted once
            run_dir = fake_run(root, agent, task, seed, 0.5)
            result = json.loads((run_dir / "result.json").read_text())
            result["snapshot"] = str(pretrain / "snapshots" / "snapshot_2000000.pt")
            (run_dir / "result.json").write_text(json.dumps(result))
    out = tmp_path / "r"
    assert main(["report", f"runs={root}/**/result.json", f"out={out}", "reps=50"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    behaviour = summary["behaviour"]["walker"]
    assert set(behaviour) == {"pretrain/action/saturated", "pretrain/actor/std"}
    assert list(behaviour["pretrain/actor/std"]) == ["seex"]  # Dreamer's runs have no actor
    std = behaviour["pretrain/actor/std"]["seex"]
    assert std["frames"] == [100, 200] and std["n"] == [2, 2] and len(std["runs"]) == 2
    assert std["mean"] == pytest.approx([0.75, 1.5])
    assert std["std"] == pytest.approx([np.std([1.0, 0.5], ddof=1), np.std([2.0, 1.0], ddof=1)])
    assert behaviour["pretrain/action/saturated"]["dreamer"]["mean"] == [0.0, 0.0]
    (figure,) = summary["figures"]["behaviour"]
    assert figure["file"] == "figures/behaviour_walker.png"
    page = report_page(out)
    assert figure["file"] in [link for kind, link in page.links if kind == "img"]


def test_score_from_eval_jsonl_and_runs_without_it(tmp_path):
    root = tmp_path / "runs"
    fake_run(root, "seex", "walker_stand", 0, 0.5, top30=0.7)
    fake_run(root, "seex", "walker_stand", 1, 0.5)
    assert main(["report", f"runs={root}/**/result.json", f"out={tmp_path / 'r'}",
                 "score=normalized_top30", "reps=100"]) == 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["tasks"]["walker_stand"]["seex"]["mean"] == 0.7
    (skipped,) = summary["skipped"]
    assert "normalized_top30" in skipped["reason"]


def test_refuses_unusable_output_and_empty_globs(tmp_path, capsys):
    fake_run(tmp_path / "runs", "seex", "walker_stand", 0, 0.5)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    assert main(["report", f"runs={tmp_path}/runs/**/result.json", f"out={mine}"]) == 2
    assert "no seex report" in capsys.readouterr().err
    assert (mine / "notes.txt").read_text() == "keep me"
    assert main(["report", f"runs={tmp_path}/nothing/**/result.json",
                 f"out={tmp_path / 'r'}"]) == 2
    assert "matches no result.json" in capsys.readouterr().err
    assert main(["report", "colour=red"]) == 2
    for _ in range(2):  # a second report into the same folder replaces the first
        assert main(["report", f"runs={tmp_path}/runs/**/result.json",
                     f"out={tmp_path / 'r'}", "reps=50"]) == 0


def test_tables_md_quotes_the_summary(report):
    _, out, summary = report
    text = (out / "tables.md").read_text()
    seex = summary["domains"]["walker"]["seex"]
    iqm = seex["iqm"]
    assert (f"| seex | 6 | {iqm['point']:.3f} [{iqm['low']:.3f}, {iqm['high']:.3f}] |"
            in text)
    pair = next(p for p in summary["improvement"]["walker"] if p["x"] == "seex")
    assert f"| seex | plan2explore | {pair['point']:.3f} [" in text
    assert "]: holds |" in text  # P = 1.0 [1.0, 1.0] lies above 0.5
    assert "| ? | walker_stand | ? | 0.421 | 0.060 |" in text  # the separation file's row
    assert "The paper" not in text and "claimed side" not in text  # no claim without analyses
