"""Options: typed dataclasses of ``key=value`` settings with help text, parsed strictly.

Every configuration (the agent's parts, each command's options) is a dataclass whose fields
carry their help text (:func:`opt`). This module is the one place that turns them into
``--help`` listings (:func:`help_text`), checks ``key=value`` arguments against them
(:func:`parse`; Hydra's commands through :func:`check_key`) and words the errors: an unknown key
names the valid keys at its level and close matches, any other problem is one line.

Light: only the standard library at import time (OmegaConf inside :func:`parse`).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import field, fields, is_dataclass
from typing import Any

from seex.errors import SeexError


def opt(default: Any, help: str, **kwargs: Any) -> Any:  # noqa: A002 - the natural name
    """A dataclass field with a default (a copy per instance for lists, dicts and dataclasses)
    and its help text in ``metadata["help"]``."""
    if isinstance(default, list | dict):
        return field(default_factory=lambda: type(default)(default), metadata={"help": help},
                     **kwargs)
    if is_dataclass(default):
        return field(default_factory=type(default), metadata={"help": help}, **kwargs)
    return field(default=default, metadata={"help": help}, **kwargs)


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> None:
    """Raise a SeexError naming the choices unless ``value`` is one of them."""
    choices = tuple(choices)
    if value not in choices:
        raise SeexError(f"{name}={value!r} is not valid; choose one of {list(choices)}")


def rows(config: Any, prefix: str = "") -> list[tuple[str, Any, str]]:
    """``(dotted key, value, help)`` for every leaf field of a dataclass instance."""
    found = []
    for f in fields(config):
        value = getattr(config, f.name)
        if is_dataclass(value):
            found += rows(value, f"{prefix}{f.name}.")
        else:
            found.append((f"{prefix}{f.name}", value, f.metadata.get("help", "")))
    return found


def valid_keys(schema: type) -> list[str]:
    """Every dotted key a dataclass schema accepts."""
    return [key for key, _, _ in rows(schema())]


#: OmegaConf's mark of an option without a default: the command line must give it.
MISSING = "???"
#: Columns of a ``--help`` listing: a help text longer than the line wraps under itself.
HELP_WIDTH = 100


def listing(entries: Iterable[tuple[str, str]], column: int = 0,
            width: int = HELP_WIDTH) -> list[str]:
    """``(name, text)`` pairs as aligned lines: the texts start in one column (``column``, or
    two spaces after the longest name) and wrap within ``width`` columns, so that a name never
    runs into its text."""
    import textwrap

    entries = list(entries)
    column = column or 2 + max((len(name) for name, _ in entries), default=0) + 2
    lines = []
    for name, text in entries:
        wrapped = textwrap.wrap(text, max(width - column, 30)) or [""]
        lines.append(f"  {name:<{column - 4}}  {wrapped[0]}")
        lines += [" " * column + more for more in wrapped[1:]]
    return lines


def help_text(command: str, schema: type, usage: str = "[key=value ...]",
              before: Iterable[tuple[str, str]] = (),
              after: Iterable[tuple[str, str]] = ()) -> str:
    """``seex <command> --help``: usage, the schema's docstring, then every option with its
    help text and default, all aligned (``before`` / ``after``: further ``(name, text)``
    entries listed first, e.g. config groups, and last, after a blank line)."""
    before, after = list(before), list(after)
    options = [(key, f"{text} " + ("[required]" if value == MISSING else f"[default: {value!r}]"))
               for key, value, text in rows(schema())]
    column = 2 + max(len(name) for name, _ in [*before, *options, *after]) + 2
    tail = ["", *listing(after, column)] if after else []
    return "\n".join([f"usage: seex {command} {usage}", "", (schema.__doc__ or "").strip(), "",
                      *listing([*before, *options], column), *tail])


def check_key(command: str, item: str, keys: list[str]) -> str:
    """The key of a ``key=value`` argument; a SeexError if it is malformed or not in ``keys``
    (an empty ``keys`` accepts any key)."""
    if "=" not in item:
        raise SeexError(f"argument {item!r} is not key=value; `seex {command} --help` lists "
                        "the options")
    key = item.split("=", 1)[0]
    if keys and key not in keys:
        raise SeexError(unknown_key(command, key, keys))
    return key


def check_required(command: str, schema: type, argv: Iterable[str]) -> None:
    """Refuse ``argv`` when it lacks an option that has no default (``MISSING``), naming each
    one with its help text."""
    given = {item.split("=", 1)[0].lstrip("+~") for item in argv if "=" in item}
    missing = [(key, text) for key, value, text in rows(schema())
               if value == MISSING and key not in given]
    if missing:
        named = "; ".join(f"{key}= — {text}" for key, text in missing)
        raise SeexError(f"missing {named}; `seex {command} --help` lists every option")


def check_once(argv: list[str]) -> None:
    """Refuse an option given twice among ``key=value`` arguments (``+key`` / ``~key`` count as
    ``key``): which one would win is nothing the user should have to know."""
    seen: dict[str, str] = {}
    for item in argv:
        if "=" not in item:
            continue
        key = item.split("=", 1)[0].lstrip("+~")
        if key in seen:
            raise SeexError(f"option '{key}' is given twice ({seen[key]} and {item}); give it "
                            "once (a sweep over values is one option: key=a,b with -m)")
        seen[key] = item


def unknown_key(command: str, key: str, keys: list[str]) -> str:
    """The error for an unknown option: close matches and the valid keys at its level."""
    close = difflib.get_close_matches(key, keys, n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(close)}? " if close else ""
    prefix = key.rsplit(".", 1)[0] + "." if "." in key else ""
    level = sorted({k[len(prefix):].split(".")[0] for k in keys if k.startswith(prefix)})
    if not level:
        level = sorted({k.split(".")[0] for k in keys})
        prefix = ""
    return (f"unknown option '{key}'; {hint}valid options{' under ' + prefix if prefix else ''}: "
            f"{', '.join(level)} (`seex {command} --help` lists them all)")


def one_line(error: Exception) -> str:
    """An OmegaConf / Hydra error as one line (without its ``full_key`` details)."""
    text = " ".join(str(error).split())
    cut = text.find(" full_key:")
    return text[:cut] if cut > 0 else text


def parse(schema: type, argv: list[str], command: str) -> Any:
    """``key=value`` arguments → a validated instance of the dataclass ``schema``."""
    from omegaconf import OmegaConf

    keys = valid_keys(schema)
    for item in argv:
        check_key(command, item, keys)
    check_required(command, schema, argv)
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), OmegaConf.from_dotlist(argv))
        return OmegaConf.to_object(merged)
    except Exception as error:  # OmegaConf's validation errors: a wrong type or value
        raise SeexError(one_line(error)) from None


def wants_help(argv: list[str]) -> bool:
    """Whether ``-h`` or ``--help`` is among the arguments."""
    return any(a in ("-h", "--help") for a in argv)
