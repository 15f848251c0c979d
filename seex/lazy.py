"""Packages that import their parts on first use.

A package ``__init__`` that imported its torch modules would make every sub-module heavy,
configs included (importing ``seex.world_model.config`` runs ``seex/world_model/__init__.py``
first). Such a package names its public objects as import strings instead::

    __getattr__, __dir__ = exports(__name__, "seex.world_model.base:WorldModel", ...)

and ``from seex.world_model import WorldModel`` imports ``seex.world_model.base`` only then.
"""

from __future__ import annotations

import pkgutil
import sys
from collections.abc import Callable
from typing import Any


def exports(package: str, *targets: str) -> tuple[Callable[[str], Any], Callable[[], list]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package`` for ``module:name`` targets."""
    names = {target.rpartition(":")[2]: target for target in targets}

    def __getattr__(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = pkgutil.resolve_name(names[name])
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(names) | set(vars(sys.modules[package])))

    return __getattr__, __dir__
