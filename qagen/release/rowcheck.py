"""What ``qagen validate`` holds every row to: its report, and the row schema
(``schemas/qa_row.schema.json``) checked column-wise with pyarrow.compute from the schema itself."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

MAX_LISTED = 50


@dataclass
class Report:
    path: str
    problems: list[str] = field(default_factory=list)
    n_problems: int = 0
    checked: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.n_problems == 0

    def add(self, msg: str) -> None:
        self.n_problems += 1
        if len(self.problems) < MAX_LISTED:
            self.problems.append(msg)

    def to_json(self) -> dict[str, Any]:
        return {"path": self.path, "ok": self.ok, "n_problems": self.n_problems, "problems": self.problems,
                "checked": self.checked}

    def text(self) -> str:
        head = f"{self.path}: " + ("OK" if self.ok else f"{self.n_problems} problem(s)")
        lines = [head] + [f"  - {p}" for p in self.problems]
        if self.n_problems > len(self.problems):
            lines.append(f"  ... and {self.n_problems - len(self.problems)} more")
        lines += [f"  {k}: {v}" for k, v in self.checked.items()]
        return "\n".join(lines)


# -- the row schema, vectorised ------------------------------------------------------------


def arrow_schema_of(row_schema: dict) -> pa.Schema:
    """The Parquet/Arrow schema a JSON row schema describes (columns in 'required' order)."""
    fields = []
    for name in row_schema["required"]:
        p = row_schema["properties"][name]
        t = p.get("type")
        if t == "string":
            fields.append((name, pa.string()))
        elif t == "integer":
            lo, hi = p.get("minimum", -(2**63)), p.get("maximum", 2**63 - 1)
            fields.append((name, pa.int32() if lo >= -(2**31) and hi < 2**31 else pa.int64()))
        elif t == "array" and p.get("items", {}).get("type") == "string":
            fields.append((name, pa.list_(pa.string())))
        elif t == "array" and p.get("items", {}).get("type") == "integer":
            fields.append((name, pa.list_(pa.int32())))
        else:
            raise ValueError(f"qa_row schema: property {name}: no Arrow type for {p}")
    return pa.schema(fields)


def row_schema_of(row_schema: dict, columns: list[str]) -> dict:
    """The row schema a release whose rules list ``columns`` is held to: those columns only (a
    release made before a column was added has none of it), in the release's order. A column
    the schema does not describe is an error."""
    unknown = [c for c in columns if c not in row_schema["properties"]]
    if unknown:
        raise ValueError(f"qa_row.schema.json describes no column {', '.join(unknown)}")
    keep = set(columns)
    return {**row_schema, "required": list(columns),
            "properties": {k: v for k, v in row_schema["properties"].items() if k in keep},
            "allOf": [{"if": c["if"], "then": {"properties": {k: v for k, v in c["then"]["properties"].items()
                                                              if k in keep}}}
                      for c in row_schema.get("allOf", []) if set(c["if"]["properties"]) <= keep]}


def _violations(col: pa.ChunkedArray | pa.Array, rule: dict) -> pa.Array:
    """Boolean array: True where a value breaks ``rule`` (a JSON-Schema property subset)."""
    bad = pc.is_null(col)
    for key, v in rule.items():
        if key == "enum":
            b = pc.invert(pc.is_in(col, value_set=pa.array(v, col.type)))
        elif key == "const":
            b = pc.not_equal(col, pa.scalar(v, col.type))
        elif key == "not":
            b = pc.invert(_violations(col, v))
        elif key == "pattern":
            b = pc.invert(pc.match_substring_regex(col, v))
        elif key == "minLength":
            b = pc.less(pc.utf8_length(col), v)
        elif key == "maxLength":
            b = pc.greater(pc.utf8_length(col), v)
        elif key == "minimum":
            b = pc.less(col, v)
        elif key == "maximum":
            b = pc.greater(col, v)
        elif key == "minItems":
            b = pc.less(pc.list_value_length(col), v)
        elif key == "maxItems":
            b = pc.greater(pc.list_value_length(col), v)
        elif key == "items":
            flat = pc.list_flatten(col)
            parents = pc.list_parent_indices(col)
            fb = _violations(flat, {k: x for k, x in v.items() if k != "type"})
            hit = pc.unique(pc.filter(parents, fb))
            b = pc.is_in(pa.array(range(len(col)), pa.int64()), value_set=hit.cast(pa.int64()))
        elif key in ("type", "description"):
            continue  # types are the Arrow schema's job
        else:
            raise ValueError(f"qa_row schema: keyword {key!r} is not supported by the vectorised check")
        bad = pc.or_(bad, pc.fill_null(b, True))
    return bad


def check_rows(table: pa.Table, row_schema: dict, report: Report, where: str) -> None:
    def flag(mask, what: str) -> None:
        n = pc.sum(mask).as_py() or 0
        if n:
            first = pc.filter(table.column("question_id"), mask)[0].as_py()
            report.add(f"{where}: {n} row(s) break {what} (first: {first})")

    for name, rule in row_schema["properties"].items():
        flag(_violations(table.column(name), rule), f"{name} {_brief(rule)}")
    for cond in row_schema.get("allOf", []):
        (ccol, crule), = cond["if"]["properties"].items()
        applies = pc.invert(_violations(table.column(ccol), crule))
        for name, rule in cond["then"]["properties"].items():
            flag(pc.and_(applies, _violations(table.column(name), rule)),
                 f"{name} {_brief(rule)} when {ccol} in {crule.get('enum')}")


def _brief(rule: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in rule.items() if k not in ("type", "description"))[:120]


__all__ = ["MAX_LISTED", "Report", "arrow_schema_of", "check_rows", "row_schema_of"]
