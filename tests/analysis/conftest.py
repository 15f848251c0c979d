"""The ``seex report`` page read as a browser reads it: ``html.parser`` walks ``index.html``."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from PIL import Image

#: Elements without an end tag.
VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source",
        "track", "wbr"}
#: Elements a ``<p>`` cannot hold (a browser would close the paragraph before them).
BLOCKS = {"div", "table", "p", "h1", "h2", "h3", "h4", "ul", "ol", "details", "pre"}
#: Words that name a statistic; a table holding numbers says in its caption which one it shows.
STATISTICS = ("mean", "s.e.", "std", "IQM", "CI", "probability", "IoU", "entropy", "normalised",
              "score", "nats", "drop")
#: A cell that holds a number: ``0.9``, ``-1``, ``0.90 ± 0.06``, ``0.75 [0.6, 0.9]``, ``n/a``.
NUMBER = re.compile(r"(-?\d|n/a)")


class Page(HTMLParser):
    """Records the page's problems (unbalanced tags, tables without a caption first) and its
    tables (caption and cells) and links (``img src``, ``a href``)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.problems: list[str] = []
        self.tables: list[dict] = []
        self.links: list[tuple[str, str]] = []
        self.counts: dict[str, int] = {}
        self.doctype = ""
        self._text: list[str] | None = None  # the caption or cell being read
        self._after_table = False

    def where(self) -> str:
        line, column = self.getpos()
        return f"line {line}:{column}"

    def handle_decl(self, decl: str) -> None:
        self.doctype = decl

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.counts[tag] = self.counts.get(tag, 0) + 1
        attributes = dict(attrs)
        if self._after_table and tag != "caption":
            self.problems.append(f"<table> without a <caption> first ({self.where()})")
        self._after_table = tag == "table"
        if "p" in self.stack and tag in BLOCKS:
            self.problems.append(f"<{tag}> inside <p> ({self.where()})")
        if tag == "table":
            self.tables.append({"caption": "", "cells": []})
        if tag in ("caption", "td") and self.tables:
            self._text = []
        if tag == "img":
            self.links.append(("img", attributes.get("src") or ""))
            if not attributes.get("alt"):
                self.problems.append(f"<img> without alt text ({self.where()})")
        if tag == "a" and attributes.get("href"):
            self.links.append(("a", attributes["href"]))
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag not in VOID:
            self.problems.append(f"self-closed <{tag}/> ({self.where()})")
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.stack.pop()

    def handle_endtag(self, tag: str) -> None:
        if tag in VOID:
            self.problems.append(f"end tag of the void element </{tag}> ({self.where()})")
            return
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes <{self.stack[-1] if self.stack else '?'}> "
                                 f"({self.where()})")
            if tag in self.stack:  # recover: close up to the matching element
                del self.stack[len(self.stack) - 1 - self.stack[::-1].index(tag):]
            return
        self.stack.pop()
        if tag in ("caption", "td") and self._text is not None:
            text = " ".join("".join(self._text).split())
            if tag == "caption":
                self.tables[-1]["caption"] = text
            else:
                self.tables[-1]["cells"].append(text)
            self._text = None

    def handle_data(self, data: str) -> None:
        if self._text is not None:
            self._text.append(data)


def page_problems(out: Path) -> tuple[list[str], Page]:
    """Everything wrong with ``out/index.html`` as a user would meet it, and the parsed page."""
    html = (out / "index.html").read_text(encoding="utf-8")
    page = Page()
    page.feed(html)
    page.close()
    problems = list(page.problems)
    if page.doctype.lower() != "doctype html":
        problems.append(f"doctype {page.doctype!r}, not 'DOCTYPE html'")
    if page.stack:
        problems.append(f"unclosed elements at the end: {page.stack}")
    for tag in ("html", "head", "body", "title"):
        if page.counts.get(tag) != 1:
            problems.append(f"{page.counts.get(tag, 0)} <{tag}> elements, not one")
    for kind, link in page.links:
        url = urlparse(link)
        if not link or url.scheme or url.netloc or link.startswith("/"):
            problems.append(f"{kind} link {link!r} is not relative to the page")
            continue
        target = out / unquote(url.path)
        if not target.is_file():
            problems.append(f"{kind} link {link!r}: no such file")
        elif kind == "img":
            try:
                with Image.open(target) as image:
                    image.load()
                    if min(image.size) == 0:
                        problems.append(f"image {link!r} is empty")
            except OSError as error:
                problems.append(f"image {link!r} does not open: {error}")
    for table in page.tables:
        if not table["caption"]:
            problems.append(f"a table without caption text (cells {table['cells'][:4]})")
        elif any(NUMBER.match(c) for c in table["cells"]) and not any(
                word in table["caption"] for word in STATISTICS):
            problems.append(f"table {table['caption']!r} holds numbers but its caption names no "
                            f"statistic ({', '.join(STATISTICS)})")
    return problems, page


@pytest.fixture
def report_page():
    """``report_page(out)``: asserts ``out/index.html`` is a well-formed page whose images open
    and whose tables name their statistic; returns the parsed page."""

    def check(out: Path) -> Page:
        problems, page = page_problems(out)
        assert not problems, "\n".join(problems)
        return page

    return check


@pytest.fixture
def report_page_problems():
    """:func:`page_problems` itself, to test the check on broken pages."""
    return page_problems
