"""Every file the project cites is in it: each relative Markdown link (and its #anchor) resolves,
and each repo-relative path named in the code or the docs (``docs/...``, ``*.md``, a module,
test, benchmark or config file) exists."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Files that commands write, named as their outputs (not files of the repository).
OUTPUTS = {"tables.md"}  # `seex report`'s tables
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
MENTION = re.compile(r"(?<![\w./:-])((?:docs/[\w./-]*\w)|(?:(?:seex|tests|bench|examples)/"
                     r"[\w./-]*\.(?:py|yaml|toml|md))|(?:[\w-]+\.md))(?:#([\w-]+))?")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def project_files(*suffixes: str) -> list[Path]:
    """Tracked and new (not ignored) files with these suffixes, the committed study aside."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, text=True, check=True).stdout.split()
    return [ROOT / name for name in listed
            if name.endswith(suffixes) and not name.startswith("results/")
            and (ROOT / name).is_file()]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    found, seen = set(), {}
    for line in FENCE.sub("", page.read_text()).splitlines():
        if match := re.match(r"#{1,6} (.+)", line):
            base = slug(match.group(1))
            count = seen.get(base, 0)
            seen[base] = count + 1
            found.add(base if count == 0 else f"{base}-{count}")
    return found


def resolve(source: Path, target: str) -> Path | None:
    """The file a relative citation in ``source`` names: beside it, at the root or in docs/."""
    for base in (source.parent, ROOT, ROOT / "docs"):
        if (base / target).exists():
            return (base / target).resolve()
    return None


def broken(source: Path, target: str, anchor: str | None) -> str | None:
    path = resolve(source, target) if target else source
    if path is None:
        return f"{source.relative_to(ROOT)}: {target} does not exist"
    if anchor and path.suffix == ".md" and anchor not in anchors(path):
        return f"{source.relative_to(ROOT)}: {target}#{anchor} names no heading of it"
    return None


def test_slug_matches_github():
    assert slug("Open-loop separation (ablation=openloop): measured, not working") == (
        "open-loop-separation-ablationopenloop-measured-not-working")
    assert slug("Environments (`seex.envs`)") == "environments-seexenvs"
    assert slug("The paper's results") == "the-papers-results"


@pytest.mark.parametrize("page", project_files(".md"), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    problems = []
    for target in LINK.findall(FENCE.sub("", page.read_text())):
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        problems.append(broken(page, path, anchor or None))
    assert [p for p in problems if p] == []


def test_every_cited_file_exists():
    problems = []
    for source in project_files(".py", ".md", ".toml", ".cff", "Makefile"):
        for match in MENTION.finditer(source.read_text()):
            target, anchor = match.group(1), match.group(2)
            if target in OUTPUTS or target.endswith(".") or "*" in target:
                continue
            problems.append(broken(source, target, anchor))
    assert sorted({p for p in problems if p}) == []


def test_a_missing_citation_is_found(tmp_path):
    page = ROOT / "docs" / "environments.md"
    assert broken(page, "benchmarks.md", "environments") is None
    assert broken(page, "benchmarks.md", "no-such-heading")
    assert broken(page, "REFERENCE" + ".md", None)  # outside the repository


def test_license_citation_and_readme_name_the_same_software_and_paper():
    import tomllib

    import yaml

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == {"text": "MIT"}
    license_text = (ROOT / "LICENSE").read_text()
    assert license_text.startswith("MIT License") and "the seex authors" in license_text
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == project["version"] and cff["license"] == "MIT"
    paper = cff["preferred-citation"]
    assert paper["type"] == "conference-paper" and len(paper["authors"]) == 7
    assert all({"family-names", "given-names"} <= set(a) for a in paper["authors"])
    head = " ".join(" ".join((ROOT / "README.md").read_text().splitlines()[:16]).split())
    assert paper["title"] in head and "NeurIPS 2024" in head and "CITATION.cff" in head
