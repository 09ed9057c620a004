"""IDF text as objects: parse, find, remove and append, keeping every other byte as it was.

An IDF object is ``Class, field, field, …;`` with ``!`` comments to the end of a line.  This
parser records each object's span in the text, so an edit removes exactly those characters and
leaves the rest of the file (comments, layout, every untouched object) byte-identical.  It does
not validate fields against the IDD: EnergyPlus does that when it reads the prepared file.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass


class IdfError(ValueError):
    """The IDF text is not what an edit needs (names the file or object)."""


@dataclass(frozen=True)
class IdfObject:
    kind: str  # the class as written, e.g. "RunPeriod"
    fields: tuple[str, ...]  # the values after the class, stripped, comments removed
    start: int  # span of the object in the text: from its class name
    end: int  # to just after its ';'

    def is_a(self, kind: str) -> bool:
        return self.kind.lower() == kind.lower()

    def field(self, index: int) -> str:
        return self.fields[index] if index < len(self.fields) else ""


def parse(text: str) -> list[IdfObject]:
    """Every object of ``text`` in order; IdfError for an object with no closing ';'."""
    objects: list[IdfObject] = []
    values: list[str] = []
    token: list[str] = []
    start = -1
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "!":
            while i < n and text[i] != "\n":
                i += 1
            continue
        if start < 0 and not c.isspace():
            start = i
        if c in ",;":
            values.append("".join(token).strip())
            token = []
            if c == ";":
                objects.append(IdfObject(values[0], tuple(values[1:]), start, i + 1))
                values, start = [], -1
        elif start >= 0:
            token.append(c)
        i += 1
    if start >= 0 and ("".join(token).strip() or values):
        raise IdfError(f"an object starting {text[start:start + 40]!r} has no closing ';'")
    return objects


def of_kind(objects: Iterable[IdfObject], kind: str) -> list[IdfObject]:
    return [o for o in objects if o.is_a(kind)]


def render(kind: str, fields: Sequence[tuple[str, str]]) -> str:
    """One object as EnergyPlus writes it: a field per line with its name as a comment."""
    lines = [f"  {kind},"]
    for index, (value, name) in enumerate(fields):
        end = ";" if index == len(fields) - 1 else ","
        lines.append(f"    {value + end:<28} !- {name}")
    return "\n".join(lines) + "\n"


def edit(text: str, remove_kinds: Iterable[str], append: Sequence[str]) -> tuple[str, int]:
    """``text`` without every object of ``remove_kinds`` (case-insensitive), with the rendered
    objects ``append`` at the end; returns the new text and how many objects were removed."""
    kinds = {k.lower() for k in remove_kinds}
    doomed = [o for o in parse(text) if o.kind.lower() in kinds]
    pieces: list[str] = []
    at = 0
    for obj in doomed:
        pieces.append(text[at:obj.start])
        at = obj.end
    pieces.append(text[at:])
    body = "".join(pieces).rstrip() + "\n\n"
    added = "".join(f"{block}\n" for block in append)
    return body + ("!- added by deploy/energyplus/model_file.py\n\n" + added if append else ""), \
        len(doomed)
