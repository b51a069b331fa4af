"""Printing text relaysim did not write itself (file names, values from a file, messages of
other libraries): on one line, with control characters (terminal escape sequences) shown as
escapes, and very long numbers shortened, so what a user gave cannot rewrite their terminal or
bury the message."""

from __future__ import annotations

import re

_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029]")
_LONG_NUMBER = re.compile(r"\d{25,}")


def escaped(text: object) -> str:
    """``text`` with control characters shown as ``\\x1b``-style escapes (newlines and tabs too)."""
    return (
        _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode(), str(text))
        .replace("\n", "\\n")
        .replace("\t", "\\t")
    )


def _shorten(match: re.Match) -> str:
    digits = match.group()
    return f"{digits[:8]}...({len(digits)} digits)"


def one_line(message: object) -> str:
    """A message as one line: line breaks (a numpy repr, a schema) become spaces, runs of spaces
    one, control characters escaped, numbers of more than 24 digits shortened."""
    text = " ".join(str(message).split())
    return _LONG_NUMBER.sub(_shorten, escaped(text))
