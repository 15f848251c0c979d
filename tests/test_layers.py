"""The package's layers: no import cycle, imports only point down, light commands stay light.

Every import in ``seex/`` counts: at module level, inside functions and under
``TYPE_CHECKING``, and import strings (``"seex.intrinsic.icm:ICM"``: the registry's methods, the
lazy exports of packages). ``from package import name`` is an import of ``package.name`` when
that is a module, else of ``package`` itself (its ``__init__``).
"""

from __future__ import annotations

import ast
import importlib.metadata
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "seex"
IMPORT_STRING = re.compile(r"^(seex(?:\.\w+)*):\w+$")

#: Layer of each part, lowest first; a module may import its own layer and the ones below.
LAYERS = [
    ("seex", "seex.errors", "seex.options", "seex.files", "seex.jsonio", "seex.lazy",
     "seex.machine"),
    ("seex.envs", "seex.types", "seex.nets", "seex.memory", "seex.augment", "seex.replay"),
    ("seex.rssm",),
    ("seex.world_model", "seex.behavior", "seex.intrinsic"),
    ("seex.agent",),
    ("seex.run",),
    ("seex.analysis",),
    ("seex.cli", "seex.demo", "seex.study"),
]


def module_names() -> dict[str, Path]:
    """``{dotted module name: file}`` of every module in the package."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def _target(name: str, modules: dict[str, Path]) -> str | None:
    """The package module an imported dotted name lives in (``None`` outside ``seex``)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every ``seex`` module that ``module`` imports, anywhere in its file."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            names = [m.group(1) for m in [IMPORT_STRING.match(node.value)] if m]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                     for alias in node.names]
        else:
            continue
        found |= {t for t in (_target(n, modules) for n in names) if t and t != module}
    return found


def import_graph() -> dict[str, set[str]]:
    modules = module_names()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle through each strongly connected component of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    components: list[list[str]] = []

    def visit(node: str) -> None:  # Tarjan's algorithm
        index[node] = low[node] = len(index)
        stack.append(node)
        for child in sorted(graph.get(node, ())):
            if child not in index:
                visit(child)
                low[node] = min(low[node], low[child])
            elif child in stack:
                low[node] = min(low[node], index[child])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return [_cycle_in(graph, set(component)) for component in components]


def _cycle_in(graph: dict[str, set[str]], members: set[str]) -> list[str]:
    """A path ``a -> ... -> a`` inside a strongly connected component (breadth first)."""
    start = min(members)
    parents: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & members):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return [*reversed(path), start]
                if child not in parents:
                    parents[child] = node
                    following.append(child)
        frontier = following
    return sorted(members)


def layer_of(module: str) -> int:
    for rank, parts in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in parts if p != "seex"):
            return rank
    return 0 if module == "seex" else -1


#: Imported only when the user opts in; a missing package is a one-line error naming it.
OPTIONAL = {"wandb"}


def third_party_imports() -> set[str]:
    """Top-level names of every package ``seex/`` imports that is not seex or the stdlib."""
    found = set()
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names) - {"seex", "__future__"}


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_third_party_imports_are_declared():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {_normal(re.split(r"[<>=!~;\[ ]", item, maxsplit=1)[0])
                for item in project["dependencies"]}
    distributions = importlib.metadata.packages_distributions()
    missing = [name for name in sorted(third_party_imports() - OPTIONAL)
               if not {_normal(d) for d in distributions.get(name, [name])} & declared]
    assert not missing, f"imported by seex but not in pyproject.toml's dependencies: {missing}"
    assert "scipy" in third_party_imports()  # analysis/coverage.py: digamma


def test_cycle_finder_reports_a_ring():
    ring = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(ring) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, "import cycles (one through each ring):\n" + "\n".join(
        " -> ".join(c) for c in found)


def test_every_module_has_a_layer():
    assert [m for m in module_names() if layer_of(m) < 0] == []


def test_imports_point_down():
    upward = [f"{module} -> {target}" for module, targets in import_graph().items()
              for target in sorted(targets) if layer_of(target) > layer_of(module)]
    assert not upward, "imports of a higher layer:\n" + "\n".join(upward)


LIGHT = """
import json, sys
from seex.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "torch": "torch" in sys.modules}))
"""


def _light(*argv: str, cwd: Path | None = None) -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    done = subprocess.run([sys.executable, "-c", LIGHT, *argv], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=120)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _every_help() -> list[tuple[str, ...]]:
    """``--help`` of seex itself, of every command, and of every sub-command."""
    from seex.analysis.commands import ANALYSES
    from seex.cli import COMMANDS

    subcommands = {"analyze": list(ANALYSES), "sweep": ["run", "status"]}
    found = [("--help",)]
    for command in COMMANDS:
        found.append((command, "--help"))
        found += [(command, sub, "--help") for sub in subcommands.get(command, [])]
    return found


LIGHT_HELP = """
import contextlib, io, json, sys
from seex.cli import main
codes = {}
for argv in json.loads(sys.argv[1]):
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        codes[" ".join(argv)] = [main(argv), text.getvalue()]
print(json.dumps({"codes": codes, "torch": "torch" in sys.modules}))
"""


def test_every_help_exits_0_with_aligned_options_and_never_imports_torch():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    argvs = _every_help()
    done = subprocess.run([sys.executable, "-c", LIGHT_HELP, json.dumps(argvs)],
                          capture_output=True, text=True, env=env, timeout=120)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["torch"] is False, "a --help imported torch"
    assert len(result["codes"]) == len(argvs) > 16
    for argv, (code, text) in result["codes"].items():
        assert code == 0 and text.startswith("usage: seex"), (argv, code, text)
        # every listed name ends two spaces or more before its text, and the texts of one
        # listing start in one column: a long name never runs into its help text
        listed = [line for line in text.splitlines() if re.match(r"  \S", line)]
        entries = [re.match(r"  (\S(?:.*?\S)?)  +\S", line) for line in listed]
        assert all(entries), (argv, [line for line, m in zip(listed, entries, strict=True)
                                     if not m])
        assert len({m.end() - 1 for m in entries}) <= 1, (argv, listed)


@pytest.mark.parametrize("argv", [("tasks",), ("analyze", "ood", "--help")])
def test_light_commands_never_import_torch(argv):
    assert _light(*argv) == {"code": 0, "torch": False}


def test_sweep_status_never_imports_torch(tmp_path):
    run = tmp_path / "pretrain" / "seex" / "none" / "s0"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text("seed: 0\n")
    (run / "done.json").write_text("{}\n")
    assert _light("sweep", "status", str(tmp_path)) == {"code": 0, "torch": False}


NAMES = """
import json, sys
from seex.agent.config import load_agent_config
from seex.intrinsic.registry import check_method, method_names
names = method_names()
for name in names:
    check_method(name)
config = load_agent_config("debug", "icm", "walker", ["intrinsic.heads=3"])
print(json.dumps({"names": list(names), "heads": config.intrinsic.heads,
                  "torch": "torch" in sys.modules}))
"""


def test_method_names_and_agent_configs_never_import_torch():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    done = subprocess.run([sys.executable, "-c", NAMES], capture_output=True, text=True,
                          env=env, timeout=120, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["torch"] is False and result["heads"] == 3
    assert {"seex", "plan2explore", "dreamer", "icm", "rnd", "lbs", "apt", "diayn",
            "aps"} <= set(result["names"])
