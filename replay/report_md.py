"""``replay report``'s Markdown: the floors' table, the distributions, the target boxes, the IoU
per type and the containment table, from the report ``replay.report.fidelity_report`` computes
(everything it shows is in that report, the floors included)."""

from __future__ import annotations

from typing import Any


def containment_markdown(c: dict[str, Any]) -> str:
    """The containment table as Markdown (the README and the release card show it too)."""
    lines = [
        "| split | container | inferred inside | of them opened first | precision | taken out opened "
        "| of them inferred | recall |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for split, by in c["table"].items():
        for t, m in by.items():
            mark = " (trusted)" if t in c["trusted"] else ""
            lines.append(f"| {split} | {t}{mark} | {m['inferred']} | {m['correct']} | "
                         f"{_fmt(m['precision'], False)} | {m['positives']} | {m['found']} | "
                         f"{_fmt(m['recall'], False)} |")
    return "\n".join(lines)


def _fmt(v: Any, pct: bool = True) -> str:
    if v is None:
        return "n/a"
    return f"{100 * v:.2f} %" if pct else f"{v:.2f}"


def render_markdown(rep: dict[str, Any]) -> str:
    """report.md: the floors' table, the distributions, the target boxes, the IoU per type and,
    with the layouts, containment."""
    lines = [
        "# Replay fidelity",
        "",
        *_floors_table(rep),
        "",
        *_distributions_table(rep),
        "",
        *_boxes_table(rep),
        "",
        *_type_iou_table(rep),
    ]
    if "containment" in rep:
        c = rep["containment"]
        lines += [
            "",
            "Containment against the expert's first pickups (the inference without the pickup "
            "correction; a pickup made while a container it opened is open says the object was in it, "
            f"one with none open that it was in none). Trusted (precision ≥ {c['precision_floor']:g} on "
            f"train and both valid splits): {', '.join(c['trusted']) or 'none'}.",
            "",
            containment_markdown(c),
        ]
    lines.append("")
    return "\n".join(lines)


def _floors_table(rep: dict[str, Any]) -> list[str]:
    f = rep["floors"]
    lines = [
        "| split | backend | episodes | quarantined | GotoLocation pose | target visible "
        "| first pickup in bbox | median pickup error px | receptacle visible |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        f"| floor | | | | ≥ {_fmt(f['goto_pose'])} | ≥ {_fmt(f['target_visible'])} | "
        f"≥ {_fmt(f['first_pickup_in_bbox'])} | < {f['median_pickup_error_px']:g} | "
        f"≥ {_fmt(f['receptacle_visible'])} |",
    ]
    for split, by in rep["splits"].items():
        for backend, m in by.items():
            ok = m["passes"]

            def cell(key: str, pct: bool = True, m=m, ok=ok) -> str:
                mark = {True: "", False: " ✗", None: ""}[ok.get(key)]
                return _fmt(m[key], pct) + mark

            lines.append(
                f"| {split} | {backend} | {m['episodes']} | {m['quarantined']} | {cell('goto_pose')} | "
                f"{cell('target_visible')} | {cell('first_pickup_in_bbox')} | "
                f"{cell('median_pickup_error_px', False)} | {cell('receptacle_visible')} |"
            )
    return lines


def _distributions_table(rep: dict[str, Any]) -> list[str]:
    lines = [
        "Distinct types seen per episode (and objects visible per state):",
        "",
        "| split | backend | min | p10 | p25 | median | p75 | p90 | max | mean "
        "| objects/state median | mean |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for split, by in rep["splits"].items():
        for backend, m in by.items():
            t, v = m["types_seen_per_episode"], m["visible_objects_per_state"]
            lines.append(
                f"| {split} | {backend} | "
                + " | ".join(f"{t[k]:g}" for k in ("p0", "p10", "p25", "p50", "p75", "p90", "p100"))
                + f" | {t['mean']:.1f} | {v['p50']:g} | {v['mean']:.1f} |"
            )
    return lines


def _boxes_table(rep: dict[str, Any]) -> list[str]:
    f = rep["floors"]
    lines = [
        f"Target boxes against the recorded ones (not cut by the frame edge; floors: median IoU "
        f"≥ {f['median_iou']:g} overall and movable, every movable type with ≥ {f['movable_type_iou'][1]} "
        f"interactions ≥ {f['movable_type_iou'][0]:g}):",
        "",
        "| split | backend | targets | median IoU | movable | static | width ratio | height ratio "
        "| centre error px | edge-cut targets | their IoU | worst movable types |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    min_n = f["movable_type_iou"][1]
    for split, by in rep["splits"].items():
        for backend, m in by.items():
            b = m["boxes"]
            worst = sorted(
                (r["median_iou"], t) for t, r in b["types"].items() if r["movable"] and r["n"] >= min_n
            )[:3]
            lines.append(
                f"| {split} | {backend} | {b['all']['n']} | {_fmt(b['all']['median_iou'], False)} | "
                f"{_fmt(b['movable']['median_iou'], False)} | {_fmt(b['static']['median_iou'], False)} | "
                f"{_fmt(b['all']['width_ratio'], False)} | {_fmt(b['all']['height_ratio'], False)} | "
                f"{_fmt(b['all']['centre_error_px'], False)} | {b['edge_cut']['n']} | "
                f"{_fmt(b['edge_cut']['median_iou'], False)} | "
                + ", ".join(f"{t} {v:.2f}" for v, t in worst)
                + " |"
            )
    return lines


def _type_iou_table(rep: dict[str, Any]) -> list[str]:
    lines = ["Median IoU per type (not cut by the frame edge; * movable):", ""]
    splits = list(rep["splits"])
    lines += ["| type | " + " | ".join(splits) + " |", "| --- |" + " ---: |" * len(splits)]
    rows: dict[str, list[str]] = {}
    for j, split in enumerate(splits):
        for m in rep["splits"][split].values():
            for t, r in m["boxes"]["types"].items():
                cells = rows.setdefault(t + ("*" if r["movable"] else ""), ["–"] * len(splits))
                cells[j] = f"{r['median_iou']:.2f} ({r['n']})"
    return lines + [f"| {t} | " + " | ".join(c) + " |" for t, c in sorted(rows.items())]


__all__ = ["containment_markdown", "render_markdown"]
