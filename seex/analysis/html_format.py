"""The building blocks of the report's HTML: numbers, tables, images and paragraphs."""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from html import escape
from typing import Any


def number(value: Any, digits: int = 3) -> str:
    """A float with ``digits`` decimals (small values in 3 significant digits); ``n/a``."""
    if value is None:
        return "n/a"
    value = float(value)
    if value != 0 and abs(value) < 10 ** -digits:
        return f"{value:.3g}"
    return f"{value:.{digits}f}"


def plus_minus(mean: Any, error: Any) -> str:
    """``mean ± error`` (``± n/a`` for an undefined error)."""
    return f"{number(mean)} ± {number(error)}"


def interval(entry: dict[str, Any]) -> str:
    """``point [low, high]``."""
    return f"{number(entry['point'])} [{number(entry['low'])}, {number(entry['high'])}]"


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]], caption: str,
          left: int | Collection[int] = 1) -> str:
    """An HTML table; cells are escaped; text columns are left-aligned: the first ``left``
    columns, or the columns whose indices ``left`` holds."""
    lefts = set(range(left)) if isinstance(left, int) else set(left)

    def cell(tag: str, value: Any, i: int) -> str:
        css = ' class="l"' if i in lefts else ""
        return f"<{tag}{css}>{escape(str(value))}</{tag}>"

    head = "".join(cell("th", h, i) for i, h in enumerate(headers))
    body = "".join("<tr>" + "".join(cell("td", v, i) for i, v in enumerate(row)) + "</tr>"
                   for row in rows)
    return (f"<table><caption>{escape(caption)}</caption><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table>")


def image(path: str, alt: str) -> str:
    """An ``<img>`` with a relative ``src``."""
    return f'<img src="{escape(path)}" alt="{escape(alt)}" loading="lazy">'


def paragraph(text: str, css: str = "") -> str:
    """An escaped paragraph, optionally with a class."""
    attribute = f' class="{css}"' if css else ""
    return f"<p{attribute}>{escape(text)}</p>"
