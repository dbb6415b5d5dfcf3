"""A question's words and their parse from one template, as CLEVR's question families are text
with slots: ``Template("what did you do just {when} you {step}?")`` writes a question
(:meth:`Template.text`) and reads its slots back (:meth:`Template.parse`), so the generator that
asks a type and the check (or reader) that reads its questions cannot drift apart.

A slot matches any text (greedily, as ``(.+)``) unless given its choices; a slot named twice is
an error. Literal text is matched as written.
"""

from __future__ import annotations

import re
import string
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Template:
    words: str  # the question with ``{slot}`` fields, as str.format writes it
    choices: dict[str, tuple[str, ...]] = field(default_factory=dict)  # slot → the words it may be

    def __post_init__(self) -> None:
        slots = self.slots
        if len(set(slots)) != len(slots) or not set(self.choices) <= set(slots):
            raise ValueError(f"template {self.words!r}: a slot named twice, or choices for a slot it lacks")
        parts = []
        for literal, slot, _, _ in string.Formatter().parse(self.words):
            parts.append(re.escape(literal))
            if slot is not None:
                opts = self.choices.get(slot)
                parts.append(f"(?P<{slot}>{'|'.join(map(re.escape, opts))})" if opts else f"(?P<{slot}>.+)")
        object.__setattr__(self, "_pattern", re.compile("^" + "".join(parts) + "$"))

    @property
    def slots(self) -> tuple[str, ...]:
        return tuple(s for _, s, _, _ in string.Formatter().parse(self.words) if s is not None)

    def text(self, **slots: str) -> str:
        """The question with ``slots`` filled in (a slot outside its choices is an error)."""
        for s, opts in self.choices.items():
            if slots.get(s) not in opts:
                raise ValueError(f"template {self.words!r}: {s}={slots.get(s)!r} is not one of {opts}")
        return self.words.format(**slots)

    def parse(self, question: str) -> dict[str, str] | None:
        """The slots of a question the template wrote; None for a question it did not."""
        m = self._pattern.match(question)  # type: ignore[attr-defined]
        return m.groupdict() if m else None


__all__ = ["Template"]
