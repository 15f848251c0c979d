"""The committed CPU studies: ``seex report`` regenerates their tables from ``results/<study>/``,
and ``docs/results.md`` quotes them as they are."""

from pathlib import Path

import pytest

from seex.cli import main

ROOT = Path(__file__).resolve().parent.parent
#: Each committed study and its fine-tuning results: cpu_study (toy_reach: 3 methods x 3 seeds x
#: 2 distractor sets), explore_study (toy_explore: 2 methods x 5 seeds x 2 distractor sets).
STUDIES = {"cpu_study": 18, "explore_study": 20}


@pytest.fixture(scope="module", params=sorted(STUDIES))
def study(request, tmp_path_factory) -> tuple[str, str]:
    """``(name, regenerated tables.md)``."""
    name = request.param
    out = tmp_path_factory.mktemp(f"{name}_report") / "report"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(ROOT)  # the analyses name their snapshots relative to the checkout
        assert main(["report", f"runs=results/{name}/**/result.json", f"out={out}"]) == 0
    return name, (out / "tables.md").read_text()


def test_the_study_is_complete_and_holds_no_machinery_state(study):
    name, _ = study
    root = ROOT / "results" / name
    results = sorted(root.glob("*/pretrain/*/*/s*/finetune/*/result.json"))
    assert len(results) == STUDIES[name]
    for pattern in ("*.pt", "replay", "checkpoints", "tb", "media"):
        assert not list(root.rglob(pattern)), pattern
    assert sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) < 10 * 2**20


def test_seex_report_regenerates_the_committed_tables(study):
    name, regenerated = study
    assert regenerated == (ROOT / "results" / name / "report" / "tables.md").read_text()


def test_docs_results_quotes_the_tables(study):
    _, regenerated = study
    page = (ROOT / "docs" / "results.md").read_text()
    for block in regenerated.strip().split("\n\n"):
        assert block in page, block.splitlines()[0]
