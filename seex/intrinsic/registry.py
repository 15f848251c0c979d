"""The methods: agent names and the import strings of their intrinsic-reward plug-ins.

Listing or checking names imports nothing heavy (no torch): a method is an import string
(``"icm": "seex.intrinsic.icm:ICM"``), imported only when an agent is built. Three sources:

* the built-in methods of :data:`BUILTIN` (and ``dreamer``, which has no intrinsic reward);
* installed packages that declare an entry point in the group ``seex.intrinsic``, e.g. in
  their ``pyproject.toml``: ``[project.entry-points."seex.intrinsic"]
  count = "my_package.count:CountReward"`` (then ``agent.name=count``);
* an import string given as the name itself: ``agent.name=my_package.my_module:MyReward``.

World model: the built-in methods in :data:`SEPARATED` use SeeX's separated world model, the
others the one-branch one; a plug-in class says which with its ``separated`` attribute (SeeX's
separated world model when it has none). The contract a plug-in implements is in
``docs/extending.md``.
"""

from __future__ import annotations

import importlib.util
import pkgutil
from collections.abc import Iterator, Mapping

from seex.errors import SeexError

BUILTIN = {
    "seex": "seex.intrinsic.disagreement:Disagreement",
    "plan2explore": "seex.intrinsic.disagreement:Disagreement",
    "icm": "seex.intrinsic.icm:ICM",
    "rnd": "seex.intrinsic.rnd:RND",
    "lbs": "seex.intrinsic.lbs:LBS",
    "apt": "seex.intrinsic.apt:APT",
    "diayn": "seex.intrinsic.diayn:DIAYN",
    "aps": "seex.intrinsic.aps:APS",
}
#: Built-in methods with the separated (endo + exo) world model.
SEPARATED = ("seex",)
#: The method without an intrinsic reward (one-branch world model, random or task actions).
DREAMER = "dreamer"
#: Entry-point group through which installed packages add methods.
GROUP = "seex.intrinsic"


def installed() -> dict[str, str]:
    """``{name: import string}`` of the methods installed packages declare (entry points)."""
    from importlib.metadata import entry_points

    return {point.name: point.value for point in entry_points(group=GROUP)}


def method_names() -> tuple[str, ...]:
    """Every method name: ``dreamer``, the built-in ones, then the installed plug-ins."""
    extra = [name for name in installed() if name not in BUILTIN and name != DREAMER]
    return (DREAMER, *BUILTIN, *extra)


def is_import_string(name: str) -> bool:
    """Whether ``name`` is ``package.module:Class`` rather than a registered name."""
    return ":" in name


def check_method(name: str) -> None:
    """Raise a SeexError unless ``name`` is a method: a registered name, or an import string
    whose module can be found (without importing it or torch)."""
    if not is_import_string(name):
        if name not in method_names():
            raise SeexError(f"unknown agent {name!r}; valid: {', '.join(method_names())}, or "
                            "an import string package.module:Class of a plug-in")
        return
    module, _, attribute = name.partition(":")
    if not module or not attribute.isidentifier():
        raise SeexError(f"agent {name!r} is not an import string package.module:Class")
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise SeexError(f"agent {name!r}: no module {module!r} can be imported; install its "
                        "package or add its folder to PYTHONPATH")


def target(name: str) -> str | None:
    """The import string of a method's plug-in (``None`` for ``dreamer``)."""
    check_method(name)
    if name == DREAMER:
        return None
    if is_import_string(name):
        return name
    return BUILTIN.get(name) or installed()[name]


def plugin_class(name: str) -> type | None:
    """The plug-in class of a method, imported now (``None`` for ``dreamer``)."""
    path = target(name)
    if path is None:
        return None
    try:
        return pkgutil.resolve_name(path)
    except (ImportError, AttributeError, ValueError) as error:
        raise SeexError(f"the plug-in {path!r} of agent {name!r} cannot be imported: "
                        f"{type(error).__name__}: {error}") from None


def separated(name: str) -> bool:
    """Whether a method uses SeeX's separated world model (imports a plug-in's class)."""
    if name == DREAMER or name in BUILTIN:
        return name in SEPARATED
    return bool(getattr(plugin_class(name), "separated", True))


class Plugins(Mapping):
    """``{name: plug-in class}`` of the built-in methods, each imported on first access."""

    def __init__(self, targets: dict[str, str]):
        self._targets = targets

    def __getitem__(self, name: str) -> type:
        if name not in self._targets:
            raise KeyError(name)
        return pkgutil.resolve_name(self._targets[name])

    def __iter__(self) -> Iterator[str]:
        return iter(self._targets)

    def __len__(self) -> int:
        return len(self._targets)


#: The built-in plug-in classes by agent name (imported when looked up).
INTRINSIC = Plugins(BUILTIN)
