"""``replay report``: how well a replay agrees with what its episode source recorded (ALFRED's
planner poses, boxes and layouts; a plain source's where its lines carry them). A measure whose
records the source lacks is n/a, never a failure.

Per split and backend:

- GotoLocation end poses versus the planner's ``loc|x|z|rot|horizon``, where the plan step records
  one (floor 99.5 %);
- the target of every interaction low action visible in the state it runs from (floor 97 %);
- pickup targets projected into the frame versus the ``bbox`` ALFRED recorded: the first pickup of
  each episode inside the box ± 5 px (floor 90 %), median centre error over all pickups (< 10 px);
- each receptacle visible from the pose the scene's layout gives (ALFRED: ``-openable.json``;
  floor 95 %; geometry model only: the simulator backends' tables do not hold those poses);
- the distribution of distinct types seen per episode, and of objects visible per state;
- the calibration evidence: every interaction's ``target_bbox`` against the box ALFRED recorded —
  median IoU, width and height ratio (ours / recorded) and centre error, overall, for movable and
  static targets and per type; targets whose recorded box the frame edge cuts are reported apart
  (the frame shrinks the recorded box). Floors: median IoU ≥ 0.55 overall and for movable
  targets, and no movable type with ≥ 20 interactions below 0.30.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from qagen.plumbing.fileio import read_json, write_bytes, write_json
from qagen.sources.base import EpisodeSource
from qagen.sources.episode import INTERACT_ACTIONS
from qagen.sources.ingest import read_episodes
from qagen.sources.registry import one_source, source_of_scenes
from qagen.sources.replay_tables import episodes_path, scenes_path, states_path

from .base import object_type
from .objects import MOVABLE
from .report_md import containment_markdown, render_markdown  # noqa: F401 (the card reads it here)
from .run import layout_of

FLOORS = {
    "goto_pose": 0.995,
    "target_visible": 0.97,
    "first_pickup_in_bbox": 0.90,
    "receptacle_visible": 0.95,
}
MAX_MEDIAN_PICKUP_ERROR_PX = 10.0
BBOX_SLACK_PX = 5
MIN_MEDIAN_IOU = 0.55  # overall and for movable targets (not cut by the frame edge)
MIN_TYPE_IOU, MIN_TYPE_N = 0.30, 20  # every movable type with that many interactions


_LOCATION = re.compile(r"[^|]*(\|-?\d+){3}\|-?\d+(\.\d*)?")


class ReplayMissing(FileNotFoundError):
    """The folder is not a replay output."""


def _splits(out: Path) -> list[str]:
    m = out / "manifest.json"
    if m.exists():
        return sorted(read_json(m).get("splits", {}))
    return sorted(p.stem for p in (out / "scenes").glob("*.parquet"))


def _rate(hits: int, total: int) -> float | None:
    return hits / total if total else None


def _split_report(out: Path, split: str, src: EpisodeSource | None) -> dict[str, dict[str, Any]]:
    """The split's measures per backend (a replay may mix backends over its scenes)."""
    scenes, st, by_ep, episodes = _read_split(out, split)
    groups: dict[str, list[dict]] = defaultdict(list)
    for s in scenes:
        groups[s["backend"]].append(s)
    return {backend: _backend_report(backend, rows, st, by_ep, episodes, src)
            for backend, rows in sorted(groups.items())}


def _read_split(out: Path, split: str) -> tuple[list[dict], dict[str, list], dict[str, list[int]], dict]:
    """A split's scene rows, the state columns the checks read, each episode's state rows (by
    position in those columns) and its replayed episodes."""
    if not (
        states_path(out, split).exists()
        and scenes_path(out, split).exists()
        and episodes_path(out, split).exists()
    ):
        raise ReplayMissing(f"{out}: states/scenes/episodes tables of {split} are missing")
    scenes = pq.read_table(scenes_path(out, split)).to_pylist()
    st = pq.read_table(
        states_path(out, split),
        columns=[
            "episode_id",
            "state_idx",
            "x",
            "z",
            "rotation",
            "horizon",
            "visible_object_ids",
            "visible_types",
            "target_u",
            "target_v",
            "target_bbox",
        ],
    ).to_pydict()
    by_ep: dict[str, list[int]] = defaultdict(list)
    for i, e in enumerate(st["episode_id"]):
        by_ep[e].append(i)
    episodes = {r.episode_id: r for r in read_episodes(out, split) if r.status == "ok"}
    return scenes, st, by_ep, episodes


def _backend_report(backend: str, rows: list[dict], st: dict[str, list], by_ep: dict[str, list[int]],
                    episodes: dict, src: EpisodeSource | None) -> dict[str, Any]:
    """Every measure of the episodes one backend replayed, and which floors they pass."""
    c: dict[str, int] = defaultdict(int)
    errs: list[float] = []
    types_per_ep: list[int] = []
    vis_per_state: list[int] = []
    agent_y: dict[str, float] = {}
    boxes: list[tuple[str, list[float], tuple[int, ...]]] = []  # (target type, ours, recorded)
    for s in rows:
        c["episodes"] += 1
        if s["status"] != "ok":
            c["quarantined"] += 1
            continue
        ep = episodes[s["episode_id"]].load()
        agent_y.setdefault(ep.scene, ep.init_action["y"])
        idx = by_ep[s["episode_id"]]
        types_per_ep.append(len({t for i in idx for t in st["visible_types"][i]}))
        vis_per_state.extend(len(st["visible_object_ids"][i]) for i in idx)
        _check_gotos(ep, idx, st, c)
        _check_interactions(ep, idx, st, c, errs, boxes)
    if src is not None and backend == "geometry":
        from .geometry import receptacle_views

        for scene, y in sorted(agent_y.items()):
            for _, ok in receptacle_views(layout_of(src, scene), y):
                c["recep_total"] += 1
                c["recep_ok"] += ok
    m = _measures(c, errs, types_per_ep, vis_per_state)
    m["boxes"] = box_evidence(boxes)
    m["passes"] = _passes(m)
    return m


def _check_gotos(ep, idx: list[int], st: dict[str, list], c: dict[str, int]) -> None:
    """Counts the GotoLocation steps whose end pose is the planner's ``loc|x|z|rot|horizon``
    (a step whose planner records no such location is not counted: a plain source need not)."""
    last_low: dict[int, int] = {}
    for la in ep.low_actions:
        last_low[la.high_idx] = la.idx
    for h in ep.steps:
        loc = h.planner.get("location") if isinstance(h.planner, dict) else None
        if h.action != "GotoLocation" or h.high_idx not in last_low or not _is_location(loc):
            continue
        i = idx[last_low[h.high_idx] + 1]
        _, gx, gz, gr, gh = loc.split("|")
        ok = (
            abs(st["x"][i] - int(gx) * 0.25) < 1e-6
            and abs(st["z"][i] - int(gz) * 0.25) < 1e-6
            and round(st["rotation"][i]) % 360 == (int(gr) * 90) % 360
            and abs(st["horizon"][i] - float(gh)) < 1e-6
        )
        c["goto_total"] += 1
        c["goto_ok"] += ok


def _is_location(loc: Any) -> bool:
    """ALFRED's ``loc|x|z|rot|horizon``: grid cells, quarter turns and a horizon in degrees."""
    return isinstance(loc, str) and _LOCATION.fullmatch(loc) is not None


def _check_interactions(ep, idx: list[int], st: dict[str, list], c: dict[str, int], errs: list[float],
                        boxes: list[tuple[str, list[float], tuple[int, ...]]]) -> None:
    """Counts the interactions whose target is visible, collects the target boxes against the
    recorded ones and each pickup's projection error, and whether the first pickup falls in its box."""
    first = True
    for la in ep.low_actions:
        if la.action not in INTERACT_ACTIONS:
            continue
        i = idx[la.idx]
        tgt = la.receptacle_object_id if la.action == "PutObject" else la.object_id
        c["target_total"] += 1
        c["target_ok"] += tgt in st["visible_object_ids"][i]
        if la.bbox is not None and st["target_bbox"][i] is not None:
            boxes.append((object_type(tgt), st["target_bbox"][i], la.bbox))
        if la.action != "PickupObject" or la.bbox is None:
            continue
        u, v = st["target_u"][i], st["target_v"][i]
        if u is None or v is None:
            c["pickup_unprojected"] += 1
            continue
        x1, y1, x2, y2 = la.bbox
        errs.append(float(np.hypot(u - (x1 + x2) / 2, v - (y1 + y2) / 2)))
        if first:
            c["first_total"] += 1
            c["first_in"] += (
                x1 - BBOX_SLACK_PX <= u <= x2 + BBOX_SLACK_PX
                and y1 - BBOX_SLACK_PX <= v <= y2 + BBOX_SLACK_PX
            )
        first = False


def _measures(c: dict[str, int], errs: list[float], types_per_ep: list[int],
              vis_per_state: list[int]) -> dict[str, Any]:
    """The rates, counts and distributions of the report, from the checks' counts."""
    tp = np.array(types_per_ep) if types_per_ep else np.zeros(1)
    vp = np.array(vis_per_state) if vis_per_state else np.zeros(1)
    pct = (0, 10, 25, 50, 75, 90, 100)
    return {
        "episodes": c["episodes"],
        "quarantined": c["quarantined"],
        "goto_pose": _rate(c["goto_ok"], c["goto_total"]),
        "goto_steps": c["goto_total"],
        "target_visible": _rate(c["target_ok"], c["target_total"]),
        "interactions": c["target_total"],
        "first_pickup_in_bbox": _rate(c["first_in"], c["first_total"]),
        "first_pickups": c["first_total"],
        "median_pickup_error_px": float(np.median(errs)) if errs else None,
        "pickups_projected": len(errs),
        "pickups_unprojected": c["pickup_unprojected"],
        "receptacle_visible": _rate(c["recep_ok"], c["recep_total"]),
        "receptacles": c["recep_total"],
        "types_seen_per_episode": {f"p{p}": float(np.percentile(tp, p)) for p in pct}
        | {"mean": float(tp.mean())},
        "visible_objects_per_state": {f"p{p}": float(np.percentile(vp, p)) for p in pct}
        | {"mean": float(vp.mean())},
    }


def _passes(m: dict[str, Any]) -> dict[str, bool | None]:
    out: dict[str, bool | None] = {
        k: (None if m[k] is None else m[k] >= floor) for k, floor in FLOORS.items()
    }
    e = m["median_pickup_error_px"]
    out["median_pickup_error_px"] = None if e is None else e < MAX_MEDIAN_PICKUP_ERROR_PX
    b = m["boxes"]
    for key in ("all", "movable"):
        v = b[key]["median_iou"]
        out[f"median_iou_{key}"] = None if v is None else v >= MIN_MEDIAN_IOU
    weak = [t for t, r in b["types"].items() if r["movable"] and r["n"] >= MIN_TYPE_N]
    ok = all(b["types"][t]["median_iou"] >= MIN_TYPE_IOU for t in weak)
    out["movable_type_iou"] = ok if weak else None
    return out


def box_evidence(boxes: list[tuple[str, list[float], tuple[int, ...]]]) -> dict[str, Any]:
    """Projected target boxes against the recorded ones: medians overall, movable / static, cut by
    the frame edge (apart), and per type (not cut)."""
    from .calibrate import cut_by_edge, iou, recorded_edges

    if not boxes:
        empty = _box_stats(np.zeros((0, 4)), np.zeros((0, 4)))
        return {"all": empty, "movable": empty, "static": empty, "edge_cut": empty, "types": {}}
    types = np.array([b[0] for b in boxes])
    ours = np.array([b[1] for b in boxes], dtype=np.float64)
    rec = np.array([b[2] for b in boxes])
    cut = cut_by_edge(rec)
    rec = recorded_edges(rec)
    movable = np.array([t in MOVABLE for t in types])
    out = {
        "all": _box_stats(ours[~cut], rec[~cut]),
        "movable": _box_stats(ours[~cut & movable], rec[~cut & movable]),
        "static": _box_stats(ours[~cut & ~movable], rec[~cut & ~movable]),
        "edge_cut": _box_stats(ours[cut], rec[cut]),
        "types": {},
    }
    ious = iou(ours, rec)
    for t in sorted(set(types[~cut].tolist())):
        sel = ~cut & (types == t)
        med = float(np.median(ious[sel]))
        out["types"][t] = {"n": int(sel.sum()), "median_iou": med, "movable": t in MOVABLE}
    return out


def _box_stats(ours: np.ndarray, rec: np.ndarray) -> dict[str, Any]:
    from .calibrate import iou

    if not len(ours):
        keys = ("median_iou", "width_ratio", "height_ratio", "centre_error_px")
        return {"n": 0, **dict.fromkeys(keys)}
    w = (ours[:, 2] - ours[:, 0]) / (rec[:, 2] - rec[:, 0])
    h = (ours[:, 3] - ours[:, 1]) / (rec[:, 3] - rec[:, 1])
    ce = np.hypot(*((ours[:, :2] + ours[:, 2:]) / 2 - (rec[:, :2] + rec[:, 2:]) / 2).T)
    return {
        "n": len(ours),
        "median_iou": float(np.median(iou(ours, rec))),
        "width_ratio": float(np.median(w)),
        "height_ratio": float(np.median(h)),
        "centre_error_px": float(np.median(ce)),
    }


def fidelity_report(
    out_dir: str | Path, alfred: Any = None, write: bool = True, source: Any = None
) -> dict[str, Any]:
    """Compute the fidelity report of a replay folder; writes ``report.json`` and ``report.md`` there.

    ``source`` (or its older spelling ``alfred``, a path there being ALFRED's): the episode source
    the replay was made from, a spec or a source; left out, ALFRED where it knows every replayed
    scene (:func:`~qagen.sources.registry.source_of_scenes`). Only the scenes' layouts are read
    from it (the receptacle and containment checks); everything else comes from the replay folder."""
    out = Path(out_dir)
    splits = _splits(out)
    if not splits:
        raise ReplayMissing(f"{out}: no replay output (manifest.json or scenes/*.parquet) found")
    src = _layout_source(out, splits, one_source(source, alfred))
    rep = {
        "floors": {
            **FLOORS,
            "median_pickup_error_px": MAX_MEDIAN_PICKUP_ERROR_PX,
            "median_iou": MIN_MEDIAN_IOU,
            "movable_type_iou": [MIN_TYPE_IOU, MIN_TYPE_N],
        },
        "splits": {s: _split_report(out, s, src) for s in splits},
    }
    if src is not None:  # the pickups' scenes need the layouts
        rep["containment"] = containment_report(src, out, splits)
    if write:
        write_json(out / "report.json", rep)
        write_bytes(out / "report.md", render_markdown(rep).encode())
    return rep


def _layout_source(out: Path, splits: list[str], spec: Any) -> EpisodeSource | None:
    """The source of the scenes' layouts (:func:`~qagen.sources.registry.source_of_scenes`): a
    plain source's own scenes are not measured against ALFRED's missing layouts."""
    scenes = {r["scene"] for s in splits if scenes_path(out, s).exists()
              for r in pq.read_table(scenes_path(out, s), columns=["scene", "status"]).to_pylist()
              if r["status"] == "ok"}
    return source_of_scenes(spec, scenes)


def containment_report(src: EpisodeSource, out: Path, splits: list[str]) -> dict[str, Any]:
    """"Starts inside" graded by the expert's first pickups (``replay.containment``), per split
    and container type, with the types it trusts and those the table would trust."""
    from .containment import (
        TRUSTED_CONTAINERS,
        TRUSTED_PRECISION,
        collect_evidence,
        containment_table,
        trusted_types,
    )

    table = containment_table(collect_evidence(src, out, splits, progress=False))
    return {"table": table, "trusted": sorted(TRUSTED_CONTAINERS), "trusted_by_table": trusted_types(table),
            "precision_floor": TRUSTED_PRECISION}
