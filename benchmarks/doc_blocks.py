"""Generated blocks of the markdown docs: the body between ``<!-- NAME:begin -->`` (and its
newline) and ``<!-- NAME:end -->``; everything outside a block is kept byte for byte.

The one reader/writer of the blocks of ``tb3nav bench docs`` (``bench:ID``), general_table.py
(``general-table``), map_table.py (``map-table``) and eval_table.py (``stage-tables``: a block
without an end marker, it runs to the end of the file: :func:`read_tail`, :func:`replace_tail`).
Standard library only (``tb3nav bench`` imports the benchmark modules to build its parsers).
"""

from __future__ import annotations

import functools
import re
from typing import Callable


def markers(name: str) -> tuple[str, str]:
    """The begin and end marker lines of block ``name`` (without their newlines)."""
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def wrap(name: str, body: str) -> str:
    """A whole block: begin marker, newline, ``body``, end marker, newline."""
    begin, end = markers(name)
    return f"{begin}\n{body}{end}\n"


@functools.lru_cache(maxsize=None)
def _pattern(name: str | None, prefix: str) -> re.Pattern[str]:
    """Blocks named ``name``, or (``name`` None) every block named ``prefix`` + ``[a-z0-9-]+``."""
    ident = re.escape(name) if name is not None else re.escape(prefix) + r"[a-z0-9-]+"
    return re.compile(rf"<!-- (?P<name>{ident}):begin -->\n(?P<body>.*?)<!-- (?P=name):end -->", re.S)


def blocks(text: str, prefix: str = "") -> list[tuple[str, str]]:
    """(name, body) of every block of ``text`` named ``prefix`` + ``[a-z0-9-]+``, in order."""
    return [(m.group("name"), m.group("body")) for m in _pattern(None, prefix).finditer(text)]


def read_block(text: str, name: str) -> str | None:
    """The body of block ``name`` in ``text`` (the first one), None if it has none."""
    m = _pattern(name, "").search(text)
    return None if m is None else m.group("body")


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the body of block ``name`` replaced by ``body`` (ValueError without one)."""
    m = _pattern(name, "").search(text)
    if m is None:
        begin, end = markers(name)
        raise ValueError(f"no {begin} ... {end} block")
    return text[: m.start("body")] + body + text[m.end("body"):]


def replace_blocks(text: str, render: Callable[[str], str], prefix: str) -> str:
    """``text`` with the body of every block ``prefix`` + ID replaced by ``render(ID)``."""
    def sub(m: re.Match[str]) -> str:
        t = m.string
        return t[m.start(): m.start("body")] + render(m.group("name")[len(prefix):]) + t[m.end("body"): m.end()]

    return _pattern(None, prefix).sub(sub, text)


def read_tail(text: str, name: str) -> str | None:
    """The text after block ``name``'s begin marker and its newline, to the end (None without it)."""
    begin, _ = markers(name)
    return text[text.index(begin) + len(begin) + 1:] if begin in text else None


def replace_tail(text: str, name: str, body: str) -> str:
    """``text`` up to block ``name``'s begin marker, the marker, a newline and ``body`` (the old
    tail dropped); ValueError without the marker."""
    begin, _ = markers(name)
    if begin not in text:
        raise ValueError(f"no {begin} block")
    return text[: text.index(begin)] + begin + "\n" + body
