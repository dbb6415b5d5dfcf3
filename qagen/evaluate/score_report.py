"""A :func:`qagen.evaluate.score.score` report as Markdown: coverage, Tables 1, 4 and 2, subsets."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .metrics import markdown_table, pct

TABLE_COLUMNS = ("seen", "unseen", "train")


def _columns(scores: Mapping[str, Any]) -> list[str]:
    return [c for c in TABLE_COLUMNS if c in scores] + sorted(set(scores) - set(TABLE_COLUMNS))


def coverage_line(coverage: Mapping[str, Mapping[str, Any]]) -> str:
    cells = [f"{s} {c['scored']:,} of {c['expected']:,} ({100 * c['share']:.1f} %)"
             for s, c in coverage.items()]
    return "Scored: " + "; ".join(cells) + "\n"


def overlap_table(overlap: Mapping[str, Mapping[str, Any]]) -> str:
    """Table 2 (see :func:`qagen.evaluate.score.error_overlap`)."""
    lines = [
        "| Question type | column | objects missed | long summary misses them too % | objects answered "
        "| long summary misses them % |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for col in _columns(overlap):
        for qtype, m in overlap[col].items():
            lines.append(f"| {qtype} | {col} | {m['missed']} | {pct(m, 'overlap')} | {m['answered']} | "
                         f"{pct(m, 'base')} |")
    return "\n".join(lines) + "\n"


def tables_markdown(part: Mapping[str, Any], baselines: Mapping[str, Any] | None) -> str:
    text = coverage_line(part["coverage"]) + "\n"
    if part["scores"]:
        text += markdown_table(part["scores"], _columns(part["scores"]),
                               title="Exact match (Table 1)" + (" beside the release's baselines" if baselines
                                                                else ""), baselines=baselines or None)
    if part["ood"]:
        text += "\n" + markdown_table(part["ood"], _columns(part["ood"]),
                                      title="Out-of-distribution questions, answer: no (Table 4)")
    if part["error_overlap"]:
        text += ("\n**Error overlap (Table 2)**: of the objects a type's answers miss that the reference "
                 "long summary names, the share the predicted long summary misses too\n\n"
                 + overlap_table(part["error_overlap"]))
    return text


def render_markdown(report: Mapping[str, Any]) -> str:
    head = f"Release `{report['release']}`"
    if report.get("predictions"):
        head += f", predictions `{report['predictions']}`"
    if report.get("subset"):
        head += f", subset `{report['subset']}`"
    text = head + "\n\n" + tables_markdown(report, report.get("baselines"))
    for name, part in (report.get("subsets") or {}).items():
        text += f"\n### Subset `{name}`\n\n" + tables_markdown(part, None)
    return text


__all__ = ["coverage_line", "overlap_table", "render_markdown", "tables_markdown"]
