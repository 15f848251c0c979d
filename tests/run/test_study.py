"""``seex study``: the study files, the commands it makes, and one tiny study end to end —
sweeps, every analysis, the report's claims, pruning, and a rerun that redoes nothing."""

import json
from pathlib import Path

import pytest

from seex.cli import main
from seex.errors import SeexError
from seex.run.grid import grid_tasks
from seex.run.sweep import SweepRunConfig, stage_commands
from seex.study import StudyConfig, analysis_commands, load_study, part_grid, run_label

# SeeX and Plan2Explore, one seed, toy_reach at the debug preset: the smallest grid that makes
# every analysis (uncertainty needs both snapshots of a seed).
TINY = """
parts:
  - {name: toy, grid: debug_toy, distractors: driving,
     analyses: [coverage, separation, uncertainty, ood]}
coverage_episodes: 2
separation_episodes: 1
uncertainty_states: 40
uncertainty_fit_updates: 10
ood_test: random
ood_episodes: 1
"""
OVERRIDES = ["pretrain_frames=400", "snapshots=[400]", "finetune_from=[400]",
             "finetune_frames=200"]


def test_the_cpu_study_names_existing_grids_and_every_analysis():
    spec = load_study("cpu_study")
    assert [p.name for p in spec.parts] == ["toy_none", "toy_driving"]
    for part in spec.parts:
        grid = part_grid(part, [])
        assert grid.preset == "small" and len(grid.finetune_from) == 1
    toy = part_grid(spec.parts[0], [])
    assert toy.distractors == "none" and len(toy.seeds) >= 3
    assert set(toy.agents) == {"seex", "plan2explore", "dreamer"}
    assert part_grid(spec.parts[1], []).distractors == "driving"


def test_the_explore_study_pretrains_toy_explore_five_seeds_with_dreamerv3_s_actor(capsys):
    spec = load_study("explore_study")
    assert [(p.name, p.distractors, p.analyses) for p in spec.parts] == [
        ("explore_none", "none", ["coverage"]), ("explore_driving", "driving", ["coverage"])]
    grid = part_grid(spec.parts[0], [])
    assert grid.pretrain_task == "toy_explore" and grid_tasks(grid) == ["toy_explore"]
    assert set(grid.agents) == {"seex", "plan2explore"} and len(grid.seeds) >= 5
    assert {"agent.behavior.actor_grad=reinforce", "agent.behavior.return_norm=true",
            "agent.behavior.actor_entropy=3e-4"} <= set(grid.extra)
    assert "task=toy_explore" in stage_commands(grid, SweepRunConfig(), Path("root"))[0]
    assert main(["study", "study=explore_study", "dry_run=true"]) == 0
    assert "grid=cpu_study_explore" in capsys.readouterr().out


def test_study_files_with_unknown_keys_parts_or_analyses_are_refused(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("parts: [{name: a, grid: debug_toy}]\nepisodes: 3\n")
    with pytest.raises(SeexError, match="unknown key.*episodes"):
        load_study(str(bad))
    bad.write_text("parts: [{name: a, grid: debug_toy, analyses: [speed]}]\n")
    with pytest.raises(SeexError, match="unknown analysis speed"):
        load_study(str(bad))
    bad.write_text("parts: [{name: a, grid: debug_toy}]\nood_episodes: many\n")
    with pytest.raises(SeexError, match="ood_episodes='many' must be of type int"):
        load_study(str(bad))
    with pytest.raises(SeexError, match="unknown study 'nope'.*cpu_study"):
        load_study("nope")
    assert main(["study", "parts=[nope]", "dry_run=true"]) == 2
    assert "unknown part(s) nope" in capsys.readouterr().err
    assert main(["study", "sedes=[0]", "dry_run=true"]) == 2  # a grid override: checked first
    err = capsys.readouterr()
    assert "sedes" in err.err and "seex sweep" not in err.out


def test_analysis_commands_of_a_part(tmp_path):
    spec = load_study("cpu_study")
    part = spec.parts[1]
    grid = part_grid(part, [])
    from seex.run.grid import expected_snapshots

    snapshots = expected_snapshots(grid, tmp_path)
    commands = analysis_commands(part, spec, grid, tmp_path, snapshots)
    kinds = [c[0] for c in commands]
    seeds, agents = len(grid.seeds), len(grid.agents)
    assert kinds.count("coverage") == seeds * agents
    assert kinds.count("separation") == seeds  # SeeX only
    assert kinds.count("uncertainty") == 2 * seeds  # random policy and SeeX's, per seed
    assert kinds.count("ood") == seeds * agents
    outs = [c[-1] for c in commands]
    assert all(o.startswith(f"out={tmp_path}/analysis/") for o in outs)
    assert len(set(outs)) == len(outs)
    ood = next(c for c in commands if c[0] == "ood")
    assert ood[1].endswith(f"finetune/toy_reach-f{grid.finetune_from[0]}-s0/snapshots/"
                           f"snapshot_{grid.finetune_frames}.pt")
    none = spec.parts[0]
    assert "uncertainty" not in {c[0] for c in analysis_commands(
        none, spec, part_grid(none, []), tmp_path, snapshots)}


def test_run_label_names_the_ablation(tmp_path):
    assert run_label(tmp_path / "pretrain" / "seex" / "none" / "s0") == "seex"
    assert run_label(tmp_path / "pretrain" / "seex" / "exclusive" / "s1") == "seex-exclusive"


def test_the_study_options_are_documented():
    assert set(StudyConfig.__dataclass_fields__) == {"study", "root", "parts", "jobs", "prune",
                                                     "dry_run"}


@pytest.mark.slow
def test_a_tiny_study_runs_analyses_reports_claims_prunes_and_resumes(tmp_path, capsys):
    study = tmp_path / "tiny.yaml"
    study.write_text(TINY)
    root = tmp_path / "study"
    assert main(["study", f"study={study}", f"root={root}", *OVERRIDES]) == 0
    analysis = root / "toy" / "analysis"
    names = sorted(p.name for p in analysis.glob("*.json"))
    assert names == ["coverage_plan2explore_s0.json", "coverage_seex_s0.json",
                     "ood_plan2explore_toy_reach-f400-s0.json", "ood_seex_toy_reach-f400-s0.json",
                     "separation_seex_s0.json", "uncertainty_random_s0.json",
                     "uncertainty_seex_s0.json"]
    assert (analysis / "separation_seex_s0.png").is_file()
    summary = json.loads((root / "report" / "summary.json").read_text())
    assert summary["counts"]["runs"] == 2 and summary["counts"]["analyses"] == 7
    claims = summary["claims"]
    assert {r["agent"] for r in claims["coverage"]["rows"]} == {"seex", "plan2explore"}
    assert [r["policy"] for r in claims["uncertainty"]["rows"]] == ["random", "seex policy"]
    assert claims["ood"]["relative"][0]["verdict"] in ("holds", "contradicted", "inconclusive")
    assert "The paper&#x27;s claims" in (root / "report" / "index.html").read_text() or \
        "The paper's claims" in (root / "report" / "index.html").read_text()
    for name in ("*.pt", "replay", "checkpoints", "tb", "media"):  # pruned
        assert not list(root.rglob(name)), name
    kept = {p.name for p in (root / "toy" / "pretrain" / "seex" / "none" / "s0").iterdir()}
    assert {"config.yaml", "metrics.jsonl"} <= kept
    stamps = {p: p.stat().st_mtime_ns for p in analysis.glob("*.json")}
    capsys.readouterr()
    assert main(["study", f"study={study}", f"root={root}", *OVERRIDES]) == 0
    printed = capsys.readouterr().out
    assert "seex analyze" not in printed  # every analysis exists: none is run again
    assert {p: p.stat().st_mtime_ns for p in analysis.glob("*.json")} == stamps
    assert json.loads((root / "report" / "summary.json").read_text())["counts"]["runs"] == 2
