"""``replay calibrate``: fit the geometry model's movable-object boxes to ALFRED's recorded ones.

ALFRED records, for every interaction, the target's bounding box in the 300×300 frame. The
evidence is one row per interaction whose target the geometry model can place: the target's
pivot and rotation as the episode placed it, the camera pose it was seen from and the recorded
box. From the train split only:

1. slices: for each sliced type and slice index, the offset in the parent's frame that brings the
   projected centre nearest the recorded one (they spread along the parent's long axis);
2. boxes: for each movable type with at least ``MIN_SAMPLES`` targets that lie where the episode
   placed them (not put by the replay's own guess) and whose recorded box the frame edge does not
   cut, the size (x, y, z) and the height of the box centre above the pivot that minimise the
   Huber-weighted box-edge residuals (Gauss–Newton on log sizes).

Static types keep their hand sizes: their recorded box covers only the part the agent faces (a
front, an opening), and fitting it made them worse. The result is ``calibration.json`` with its
provenance: ALFRED checksums, samples per type, median IoU and residuals before and after.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.executor import map_items
from qagen.plumbing.fileio import write_json, write_parquet
from qagen.sources.base import EpisodeSource
from qagen.sources.episode import Episode

from . import camera
from .base import SceneLayout
from .objects import MOVABLE, REPLAY_MODEL_VERSION, SLICES, hand_box, rotation, slice_offset_of

MIN_SAMPLES = 20
EDGE_PX = 1  # a recorded box within this of the frame edge is cut by it
MIN_SLICE_SAMPLES = 5
MIN_SIZE = 0.005  # m: a fitted box keeps some thickness (a face seen edge-on is still a box)
HUBER = 0.1  # residuals are box-edge errors over the recorded box's size
_SLICE_TYPES = {piece for piece, _ in SLICES.values()}

EVIDENCE_SCHEMA = pa.schema(
    [
        ("episode_id", pa.string()),
        ("split", pa.string()),
        ("low_idx", pa.int32()),
        ("action", pa.string()),
        ("object_id", pa.string()),
        ("type", pa.string()),
        ("movable", pa.bool_()),
        ("moved", pa.bool_()),  # not where the episode placed it (the replay's own guess)
        ("piece", pa.int32()),  # slice index; -1 for a whole object
        ("pivot", pa.list_(pa.float64(), 3)),  # a slice: its parent's pivot
        ("euler", pa.list_(pa.float64(), 3)),
        ("pose", pa.list_(pa.float64(), 5)),  # x, y, z, rotation, horizon of the state
        ("bbox", pa.list_(pa.int32(), 4)),  # recorded [x1, y1, x2, y2]
        ("model_bbox", pa.list_(pa.float64(), 4)),  # the replay's target_bbox (null: none)
    ]
)


# -- evidence ---------------------------------------------------------------------------------
def episode_evidence(ep: Episode, layout: SceneLayout) -> list[dict[str, Any]]:
    """One row per interaction with a recorded box whose target the geometry model places."""
    from .geometry import _target, follow_poses
    from .scene import SceneState

    poses = follow_poses(ep)
    scene = SceneState(ep, layout, poses)
    eye, cam = camera.frames(poses)
    rows = []
    for la in ep.low_actions:
        if la.object_id is None:
            continue
        tgt = _target(la)
        o = scene.objs.get(tgt) if tgt else None
        if la.bbox is not None and o is not None and o.exists:
            piece = -1
            src = o
            if scene._is_piece(o.oid):
                piece = int(o.oid.rsplit("_", 1)[1])
                src = scene.objs[o.oid.rsplit("|", 1)[0]]
            k = la.idx
            box = camera.box_pixels(o.centre, o.axes, cam_frames=(eye[k : k + 1], cam[k : k + 1]))
            rows.append(
                {
                    "episode_id": ep.episode_id,
                    "split": ep.split,
                    "low_idx": k,
                    "action": la.action,
                    "object_id": o.oid,
                    "type": o.type,
                    "movable": o.movable,
                    "moved": bool(o.moved),
                    "piece": piece,
                    "pivot": [float(v) for v in src.pivot],
                    "euler": [float(v) for v in src.euler],
                    "pose": [float(v) for v in poses[k]],
                    "bbox": list(la.bbox),
                    "model_bbox": list(box) if box is not None else None,
                }
            )
        scene.apply(la.idx, la.action, la.object_id, la.receptacle_object_id, poses[la.idx])
    return rows


_LAYOUTS: dict[str, SceneLayout] = {}


def _init(layouts: dict[str, SceneLayout]) -> None:
    _LAYOUTS.clear()
    _LAYOUTS.update(layouts)


def _evidence_item(item: tuple[bytes, str]) -> list[dict[str, Any]]:
    episode_json, scene = item
    try:
        return episode_evidence(Episode.from_json(episode_json), _LAYOUTS[scene])
    except Exception:  # an episode the replay quarantines gives no evidence
        return []


def collect_evidence(
    src: EpisodeSource, work: Path, split: str, workers: int | None = None, progress: bool = True
) -> pa.Table:
    """Evidence rows of one split (ingested into ``work``), mapped over the shared executor."""
    from qagen.sources.ingest import ingest, read_episodes

    from .run import layout_of

    ingest(src, [split], work, progress=progress)
    rows = [r for r in read_episodes(work, split) if r.status == "ok"]
    layouts = {s: layout_of(src, s) for s in sorted({r.scene for r in rows})}
    items = [(r.episode, r.scene) for r in rows]
    out = map_items(
        _evidence_item,
        items,
        workers=workers,
        desc=f"evidence {split}",
        progress=progress,
        initializer=_init,
        initargs=(layouts,),
    )
    return pa.Table.from_pylist([r for rs in out for r in rs], schema=EVIDENCE_SCHEMA)


# -- projection of many boxes -------------------------------------------------------------------
def project_boxes(centre: np.ndarray, axes: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(n, 4) frame-clipped pixel boxes of n boxes seen from n poses (``camera.project_boxes``)."""
    eye, cam = camera.frames(poses)
    return camera.project_boxes(centre, axes, eye, cam)


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of (n, 4) boxes [x1, y1, x2, y2] (continuous pixel edges); 0 where a is NaN."""
    ix = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = ix * iy
    union = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]) + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        out = inter / union
    return np.nan_to_num(out, nan=0.0)


def recorded_edges(bbox: np.ndarray) -> np.ndarray:
    """ALFRED's inclusive pixel indices [x1, y1, x2, y2] → continuous edges."""
    b = np.asarray(bbox, dtype=np.float64).copy()
    b[:, 2:] += 1.0
    return b


def cut_by_edge(bbox: np.ndarray) -> np.ndarray:
    b = np.asarray(bbox)
    hi = camera.IMAGE_SIZE - 1 - EDGE_PX
    return (b[:, 0] <= EDGE_PX) | (b[:, 1] <= EDGE_PX) | (b[:, 2] >= hi) | (b[:, 3] >= hi)


# -- the fit ------------------------------------------------------------------------------------
class _Samples:
    """The evidence of one type as arrays: pivots, rotations, poses, recorded boxes."""

    def __init__(self, t: pa.Table, offsets: dict[str, Any] | None = None):
        self.pivot = np.array(t["pivot"].to_pylist(), dtype=np.float64)
        self.rot = np.array([rotation(*e) for e in t["euler"].to_pylist()]).reshape(-1, 3, 3)
        self.pose = np.array(t["pose"].to_pylist(), dtype=np.float64)
        self.rec = recorded_edges(np.array(t["bbox"].to_pylist()))
        piece = np.array(t["piece"].to_pylist())
        if offsets is not None:  # a slice sits at its offset in the parent's frame
            offs = np.array([slice_offset_of(offsets, i) for i in piece]).reshape(-1, 3)
            self.pivot = self.pivot + np.einsum("nij,nj->ni", self.rot, offs)

    def boxes(self, size: np.ndarray, offset: np.ndarray) -> np.ndarray:
        axes = np.transpose(self.rot * (size / 2)[None, None, :], (0, 2, 1))
        centre = self.pivot + np.einsum("nij,j->ni", self.rot, offset)
        return project_boxes(centre, axes, self.pose)


def _residuals(s: _Samples, p: np.ndarray) -> np.ndarray:
    box = s.boxes(np.exp(p[:3]), p[3:])
    scale = np.maximum(np.sqrt((s.rec[:, 2] - s.rec[:, 0]) * (s.rec[:, 3] - s.rec[:, 1])), 4.0)
    r = (box - s.rec) / scale[:, None]
    return np.nan_to_num(r, nan=1.0).ravel()


def _huber_cost(r: np.ndarray) -> float:
    a = np.abs(r)
    return float(np.sum(np.where(a <= HUBER, 0.5 * a * a, HUBER * (a - 0.5 * HUBER))))


def fit_box(s: _Samples, size0: np.ndarray, centre0: np.ndarray, iters: int = 30) -> tuple[np.ndarray, float]:
    """Log size (3,) and box centre relative to the pivot (3,), object frame, minimising the Huber
    box-edge cost (damped Gauss–Newton, IRLS weights) from a start; returns (params, cost)."""
    p = np.array([*np.log(np.maximum(size0, 0.005)), *centre0], dtype=np.float64)
    n = len(p)
    lam = 1e-3
    cost = _huber_cost(_residuals(s, p))
    for _ in range(iters):
        r = _residuals(s, p)
        w = np.where(np.abs(r) <= HUBER, 1.0, HUBER / np.maximum(np.abs(r), 1e-12))
        J = np.empty((len(r), n))
        for j in range(n):
            q = p.copy()
            q[j] += 1e-4 if j < 3 else 1e-5
            J[:, j] = (_residuals(s, q) - r) / (q[j] - p[j])
        JW = J * w[:, None]
        step = np.linalg.solve(JW.T @ J + lam * np.eye(n), -JW.T @ r)
        step[:3] = np.clip(step[:3], -0.5, 0.5)
        step[3:] = np.clip(step[3:], -0.1, 0.1)
        new = p + step
        new_cost = _huber_cost(_residuals(s, new))
        if new_cost < cost:
            p, cost, lam = new, new_cost, lam / 3
            if np.abs(step).max() < 1e-5:
                break
        else:
            lam *= 10
    return p, cost


def fit_slices(ev: pa.Table) -> dict[str, Any]:
    """Per slice type and index: the offset (parent frame, from the parent's pivot) that brings the
    projected slice centre nearest the recorded box centre (median over its samples, 1 cm grid)."""
    g, gy = np.arange(-0.2, 0.2001, 0.01), np.arange(-0.1, 0.1001, 0.02)
    grid = np.stack(np.meshgrid(g, gy, g, indexing="ij"), -1).reshape(-1, 3)
    out = {}
    for piece_type in sorted(_SLICE_TYPES):
        t = ev.filter(pc.equal(ev["type"], piece_type))
        if t.num_rows < MIN_SAMPLES:
            continue
        s = _Samples(t)
        _, lift = hand_box(piece_type)
        idx = np.array(t["piece"].to_pylist())
        rc = (s.rec[:, :2] + s.rec[:, 2:]) / 2
        eye, cam = camera.frames(s.pose)
        offsets: list[list[float] | None] = []
        for i in range(int(idx.max()) + 1):
            m = idx == i
            if m.sum() < MIN_SLICE_SAMPLES:
                offsets.append(None)
                continue
            world = s.pivot[m][:, None, :] + np.einsum("nij,gj->ngi", s.rot[m], grid + lift)
            cc = np.einsum("ngk,nak->nga", world - eye[m][:, None, :], cam[m])
            with np.errstate(divide="ignore", invalid="ignore"):
                u = camera.IMAGE_SIZE / 2 + camera.FOCAL * cc[..., 0] / cc[..., 2]
                v = camera.IMAGE_SIZE / 2 - camera.FOCAL * cc[..., 1] / cc[..., 2]
            err = np.nan_to_num(np.hypot(u - rc[m][:, None, 0], v - rc[m][:, None, 1]), nan=1e3)
            best = grid[int(np.argmin(np.median(err, axis=0)))]
            offsets.append([round(float(x), 3) for x in best])
        out[piece_type] = {"offsets": offsets, "n": [int((idx == i).sum()) for i in range(len(offsets))]}
    return out


def _median_iou(s: _Samples, size: np.ndarray, offset: np.ndarray) -> float:
    return float(np.median(iou(s.boxes(size, offset), s.rec)))


def fit_samples(ev: pa.Table) -> pa.Table:
    """The rows a box is fitted to: targets where the episode placed them, not cut by the frame."""
    ev = ev.filter(pc.invert(ev["moved"]))
    return ev.filter(pa.array(~cut_by_edge(np.array(ev["bbox"].to_pylist()).reshape(-1, 4))))


def _fit_type(tab: pa.Table, t: str, slices: dict[str, Any]) -> dict[str, Any]:
    s = _Samples(tab, slices.get(t))
    size0, off0 = hand_box(t)
    # the long axis of a hand size may lie on the wrong local axis: start from both footprints
    fits = [fit_box(s, size0, off0), fit_box(s, size0[[2, 1, 0]], off0)]
    p, cost = min(fits, key=lambda f: f[1])
    size, centre = np.round(np.maximum(np.exp(p[:3]), MIN_SIZE), 4), np.round(p[3:], 4)
    r = _residuals(s, np.array([*np.log(size), *centre])).reshape(-1, 4)
    return {
        "size": size.tolist(),
        "centre": centre.tolist(),
        "n": tab.num_rows,
        "median_iou_hand": round(_median_iou(s, size0, off0), 4),
        "median_iou_fit": round(_median_iou(s, size, centre), 4),
        "median_abs_edge_residual": round(float(np.median(np.abs(r))), 4),
        "huber_cost_per_sample": round(cost / tab.num_rows, 5),
    }


def fit(evidence: pa.Table, inputs: dict[str, str], valid: pa.Table | None = None) -> dict[str, Any]:
    """The calibration from train evidence: slices, then a box for every movable type with
    ``MIN_SAMPLES`` fit rows; a static type's fitted box is kept only where ``valid`` evidence
    (both valid splits) shows a higher median IoU than its hand box on ``MIN_SAMPLES`` rows."""
    ev = fit_samples(evidence)
    slices = fit_slices(ev.filter(ev["movable"]))
    vev = fit_samples(valid) if valid is not None else None
    types: dict[str, Any] = {}
    rejected: dict[str, Any] = {}
    for t in sorted(set(ev["type"].to_pylist())):
        tab = ev.filter(pc.equal(ev["type"], t))
        if tab.num_rows < MIN_SAMPLES:
            continue
        entry = _fit_type(tab, t, slices)
        if t not in MOVABLE:
            vt = vev.filter(pc.equal(vev["type"], t)) if vev is not None else None
            if vt is None or vt.num_rows < MIN_SAMPLES:
                continue
            sv = _Samples(vt)
            hand = _median_iou(sv, *hand_box(t))
            fitted = _median_iou(sv, np.array(entry["size"]), np.array(entry["centre"]))
            entry["valid"] = {
                "n": vt.num_rows,
                "median_iou_hand": round(hand, 4),
                "median_iou_fit": round(fitted, 4),
            }
            if fitted <= hand:
                rejected[t] = entry
                continue
        types[t] = entry
    return {
        "about": "Object boxes and slice positions of the geometry replay, fitted by `replay "
        "calibrate` on ALFRED train interactions (recorded target boxes not cut by the frame edge, "
        "targets where the episode placed them). size: full extents in the object's frame (m; a "
        "static object's frame faces the agent that works it); centre: box centre relative to the "
        "pivot, same frame; slices: offset of slice i from the parent's pivot in the parent's "
        "frame. Residuals are box-edge errors over the recorded box's size. Static types are kept "
        "only where both valid splits agree better than the hand box (static_rejected: the rest).",
        "replay_model_version": REPLAY_MODEL_VERSION,
        "fitted_on": {
            "split": "train",
            "alfred_sha256": inputs,
            "samples": evidence.num_rows,
            "samples_fitted": ev.num_rows,
            "min_samples": MIN_SAMPLES,
            "huber": HUBER,
        },
        "types": types,
        "static_rejected": rejected,
        "slices": slices,
    }


FIT_SPLIT, CHECK_SPLITS = "train", ("valid_seen", "valid_unseen")


def evidence(
    src: EpisodeSource, work: Path, split: str, workers: int | None = None, progress: bool = True
) -> pa.Table:
    """``collect_evidence`` cached as ``<work>/evidence_<split>.parquet`` beside the ALFRED
    checksums and model version it was collected under."""
    import pyarrow.parquet as pq

    from qagen.plumbing.fileio import read_json

    stamp_v = {"inputs": src.checksums([split]), "replay_model_version": REPLAY_MODEL_VERSION}
    cached, stamp = work / f"evidence_{split}.parquet", work / f"evidence_{split}.json"
    if cached.exists() and stamp.exists() and read_json(stamp) == stamp_v:
        return pq.read_table(cached)
    ev = collect_evidence(src, work, split, workers=workers, progress=progress)
    write_parquet(cached, ev)
    write_json(stamp, stamp_v)
    return ev


def calibrate(
    alfred: str | Path | EpisodeSource | None,
    out: str | Path,
    work: str | Path = "build/calibrate",
    workers: int | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Collect the evidence (train to fit, both valid splits to check the static boxes; cached in
    ``work``), fit, and write the calibration JSON to ``out``; returns it."""
    from qagen.sources.registry import one_source, open_source

    # ALFRED's recorded boxes are what the model is fitted to: a path here is ALFRED's
    src = open_source(one_source(None, alfred))
    work = Path(work)
    train = evidence(src, work, FIT_SPLIT, workers, progress)
    valid = pa.concat_tables([evidence(src, work, s, workers, progress) for s in CHECK_SPLITS])
    result = fit(train, src.checksums([FIT_SPLIT, *CHECK_SPLITS]), valid)
    write_json(Path(out), result)
    return result
