"""The JSON Schemas of a release, with their question-type parts written from the records.

``schemas/qa_row.schema.json`` and ``schemas/manifest.schema.json`` are committed (a reader
outside Python uses them as they are). Their columns, patterns and descriptions are written by
hand; what depends on the question types is generated from :mod:`qagen.plumbing.qtypes`: the
``qtype`` and ``category`` enums and one ``if``/``then`` rule per type (``allOf``) of the row
schema, the manifest's list of types (``$defs/qtype``) and the balance each type keeps.
``python scripts/schemas.py`` rewrites those parts in the committed files; ``--check`` (and a
test) says when a file is not what the records make. :func:`load_schema` gives a schema with the
parts of every type known now, a type registered after import included, so ``validate`` holds a
new type to its own record.
"""

from __future__ import annotations

import re
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import orjson

from .qtypes import CATEGORIES, SPECS, QTypeSpec
from .schema import OOD_SPLIT

GENERATED = ("qa_row.schema.json", "manifest.schema.json")
# The columns that place a row in an episode: empty in the ood split, set everywhere else.
_EPISODE = ("episode_id", "task_path", "scene", "task_type")
_YES_NO = ["yes", "no"]


def _names_rule(names: str) -> dict[str, int] | None:
    return {"always": {"minimum": 0}, "never": {"maximum": -1}}.get(names)


def row_rule(s: QTypeSpec) -> dict[str, Any]:
    """What every row of type ``s`` must hold beside the columns' own rules: an ``if`` on its
    qtype and a ``then`` per column, in column order."""
    # the splits are the episode source's own (ALFRED's three, or a plain file's): any but ood
    then: dict[str, Any] = {"split": {"enum": [OOD_SPLIT]} if s.ood else {"not": {"const": OOD_SPLIT}}}
    for c in _EPISODE:
        then[c] = {"enum": [""]} if s.ood else {"minLength": 1}
    then["category"] = {"enum": [s.category]}
    if s.answers == "yes_no":
        then["answer"] = {"enum": ["no"] if s.ood else _YES_NO}
    elif s.answers in ("either_or", "step"):
        then["answer"] = {"not": {"enum": _YES_NO}}
    then["choices"] = {"minItems": 2, "maxItems": 2} if s.answers == "either_or" else {"maxItems": 0}
    then["objects"] = {"minItems": s.objects, "maxItems": s.objects} if s.objects else {"maxItems": 0}
    for col, names in (("high_idx", s.step), ("annotation_idx", s.annotation)):
        if (r := _names_rule(names)) is not None:
            then[col] = r
    return {"if": {"properties": {"qtype": {"enum": [s.name]}}}, "then": {"properties": then}}


def with_qtypes(name: str, schema: dict[str, Any]) -> dict[str, Any]:
    """``schema`` (the file ``name``) with its question-type parts made from the records."""
    out = orjson.loads(orjson.dumps(schema))  # a copy: the caller's dict stays as it was
    qtypes = list(SPECS)
    if name == "qa_row.schema.json":
        out["properties"]["qtype"]["enum"] = qtypes
        out["properties"]["category"]["enum"] = [c for c in CATEGORIES if any(
            s.category == c for s in SPECS.values())]
        out["allOf"] = [row_rule(s) for s in SPECS.values()]
    elif name == "manifest.schema.json":
        out.setdefault("$defs", {})["qtype"] = {"enum": qtypes}
        split = out["properties"]["splits"]["additionalProperties"]["properties"]
        split["balance"]["properties"] = {
            s.name: {"$ref": f"#/$defs/balance_{s.answers}"}
            for s in SPECS.values() if s.answers in ("yes_no", "either_or")
        }
    else:
        raise ValueError(f"{name}: not a schema with question-type parts (those are {', '.join(GENERATED)})")
    return out


def committed(name: str) -> dict[str, Any]:
    """The schema file as shipped in the package (``schemas/`` at the repo root links there)."""
    return orjson.loads(resources.files("qagen").joinpath(f"schemas/{name}").read_bytes())


def load_schema(name: str) -> dict[str, Any]:
    """The schema ``name``; for the generated ones, with the parts of every type known now."""
    schema = committed(name)
    return with_qtypes(name, schema) if name in GENERATED else schema


def checker(schema: dict[str, Any]) -> Any:
    """A JSON-Schema 2020-12 validator of ``schema`` whose patterns read as the standard says.

    JSON Schema's patterns are ECMA-262 regular expressions, in which ``$`` is the end of the text;
    in Python's ``re`` (which ``jsonschema`` uses) it also matches before a final newline, so a
    question ending in a newline passed the question's pattern, which the vectorised row check
    (RE2, as ECMA) rejects. Here a pattern's final ``$`` is Python's end of text."""
    import jsonschema

    def pattern(validator, patrn, instance, schema):
        if validator.is_type(instance, "string") and not _python_pattern(patrn).search(instance):
            yield jsonschema.ValidationError(f"{instance!r} does not match {patrn!r}")

    cls = jsonschema.validators.extend(jsonschema.Draft202012Validator, {"pattern": pattern})
    return cls(schema)


@lru_cache(maxsize=256)
def _python_pattern(ecma: str) -> re.Pattern:
    ends = ecma.endswith("$") and not ecma.endswith("\\$")
    return re.compile(ecma[:-1] + r"\Z" if ends else ecma)


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """A schema file's bytes: two-space indent, keys in the order written, a final newline."""
    return orjson.dumps(schema, option=orjson.OPT_INDENT_2) + b"\n"


def stale(folder: Path) -> list[str]:
    """The generated schema files in ``folder`` that differ from what the records make."""
    out = []
    for name in GENERATED:
        path = folder / name
        have = path.read_bytes()
        if schema_bytes(with_qtypes(name, orjson.loads(have))) != have:
            out.append(str(path))
    return out


__all__ = ["GENERATED", "checker", "committed", "load_schema", "row_rule", "schema_bytes", "stale",
           "with_qtypes"]
