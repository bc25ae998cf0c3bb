"""The generated part of a document: the lines between a script's two markers."""

from __future__ import annotations

from pathlib import Path


def rewrite(doc: Path, begin: str, end: str, lines: list[str]) -> None:
    """Replace what lies between `begin` and `end` in `doc` (markers kept) by `lines`."""
    text = doc.read_text()
    start, stop = text.index(begin), text.index(end) + len(end)
    doc.write_text(text[:start] + "\n".join([begin, "", *lines, "", end]) + text[stop:])
