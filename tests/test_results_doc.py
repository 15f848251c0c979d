"""The committed CPU study: ``seex report`` regenerates its tables from ``results/cpu_study/``,
and ``docs/results.md`` quotes them as they are."""

from pathlib import Path

import pytest

from seex.cli import main

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "results" / "cpu_study"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("study_report") / "report"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(ROOT)  # the analyses name their snapshots relative to the checkout
        assert main(["report", "runs=results/cpu_study/**/result.json", f"out={out}"]) == 0
    return (out / "tables.md").read_text()


def test_the_study_is_complete_and_holds_no_machinery_state():
    results = sorted(STUDY.glob("*/pretrain/*/*/s*/finetune/*/result.json"))
    assert len(results) == 18  # toy_reach: 3 methods x 3 seeds x 2 distractor sets
    for name in ("*.pt", "replay", "checkpoints", "tb", "media"):
        assert not list(STUDY.rglob(name)), name
    assert sum(p.stat().st_size for p in STUDY.rglob("*") if p.is_file()) < 10 * 2**20


def test_seex_report_regenerates_the_committed_tables(regenerated):
    assert regenerated == (STUDY / "report" / "tables.md").read_text()


def test_docs_results_quotes_the_tables(regenerated):
    page = (ROOT / "docs" / "results.md").read_text()
    for block in regenerated.strip().split("\n\n"):
        assert block in page, block.splitlines()[0]
