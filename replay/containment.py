"""Which objects start inside a closed container, and how far that inference can be trusted.

ALFRED does not record what a closed fridge, cabinet or drawer holds. The geometry backend
infers it (``replay.scene``): an object starts inside the nearest hiding container whose
*interior* holds its position. A static container's interior is a box in the container's own
frame (its front faces the agent that works it, x to the agent's right, z away from it),
fitted here on train; a type with too little evidence keeps its hand volume.

The evidence is ALFRED's expert, which picks up only what it sees: its first ``PickupObject``
of an object made while a container it opened where it stands is still open says the object
was in the last such container; one made with none open there says it was in none (a fridge
left open while the agent walks to a counter is not where the knife it picks up came from).
``pickup_evidence`` collects those pickups with the inference run *without* the pickup
correction (which would otherwise grade itself), ``containment_table`` turns them into
precision and recall per container type and split, and a container type is *trusted* to
hide what it holds only where that precision is at least ``TRUSTED_PRECISION`` on train and on
both validation splits (``TRUSTED_CONTAINERS``, held by the fidelity tests against the real
data). The model
itself (the fitted interiors and the trusted types) lives in ``replay.objects``, which the
scene reads; this module measures it.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from qagen.sources.episode import Episode

from .base import ReplayError, SceneLayout
from .objects import (  # the model, re-exported
    HIDING_CONTAINERS,
    INTERIORS_FILE,
    TRUSTED_CONTAINERS,
    interiors,
)

TRUSTED_PRECISION = 0.95
# The interior fit: per axis, the central INTERIOR_QUANTILE..(100 - it) percentiles of the
# train objects taken out of an opened container, widened by INTERIOR_MARGIN metres on each side.
INTERIOR_QUANTILE = 1.0
INTERIOR_MARGIN = 0.03
# A trusted container keeps what it holds from counting as seen or near, so its interior must hold
# every object the expert took out of one: the whole span of train's pickups (no tail cut), widened
# as every interior is, so that it holds all the untrimmed fit held and more.
TRUSTED_QUANTILE = 0.0
TRUSTED_MARGIN = INTERIOR_MARGIN
INTERIOR_MIN_N = 10  # fewer pickups than this: the type keeps its hand volume
SPLITS = ("train", "valid_seen", "valid_unseen")


def pickup_evidence(ep: Episode, layout: SceneLayout) -> list[dict[str, Any]]:
    """One row per first pickup of an object the scene places: the container the inference puts
    it in (uncorrected; None: none), the containers opened where the agent stands and open when
    it was picked up (the last one opened is where the expert took it from), and the object's
    position in the frame of every hiding container of the scene near it (what the interior fit
    reads)."""
    from .geometry import follow_poses
    from .scene import SceneState

    scene = SceneState(ep, layout, follow_poses(ep), correct=False)
    boxes = [o for o in scene.objs.values() if o.type in HIDING_CONTAINERS and not o.movable]
    rows = []
    for oid, _, here in scene.first_pickups(ep):
        o = scene.objs.get(oid)
        if o is None:
            continue
        open_now = [c for c in here if c in scene.objs and scene.objs[c].type in HIDING_CONTAINERS]
        local = {}
        for b in boxes:
            p = b.rot.T @ (o.pivot - b.pivot)
            if np.all(np.abs(p) < 2.0):
                local[b.oid] = [round(float(v), 4) for v in p]
        rows.append({
            "split": ep.split, "episode_id": ep.episode_id, "object_id": oid, "type": o.type,
            "inferred": o.container, "open": open_now, "local": local,
        })
    return rows


def fit_interiors(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The interiors of the container types with enough train pickups from them opened."""
    by_type: dict[str, list[list[float]]] = defaultdict(list)
    for r in rows:
        if r["split"] == "train" and r["open"] and r["open"][-1] in r["local"]:
            by_type[r["open"][-1].split("|", 1)[0]].append(r["local"][r["open"][-1]])
    types = {}
    for t, pts in sorted(by_type.items()):
        if len(pts) < INTERIOR_MIN_N:
            continue
        a = np.array(pts)
        trusted = t in TRUSTED_CONTAINERS
        q, m = (TRUSTED_QUANTILE, TRUSTED_MARGIN) if trusted else (INTERIOR_QUANTILE, INTERIOR_MARGIN)
        lo = np.percentile(a, q, axis=0) - m
        hi = np.percentile(a, 100 - q, axis=0) + m
        # rounded outwards, so that the written box still holds every point it was fitted on
        types[t] = {"low": [math.floor(float(v) * 1e4) / 1e4 for v in lo],
                    "high": [math.ceil(float(v) * 1e4) / 1e4 for v in hi],
                    "n": len(pts), "quantile": q, "margin": m}
    return {
        "about": "Interiors of static hiding containers, in the container's frame (x right, y up, "
                 "z away from the agent that works it), relative to its objectId position; "
                 "fitted by replay.containment.fit_interiors on train's first pickups from one "
                 "opened where the agent stood; a trusted type's spans all of them.",
        "quantile": INTERIOR_QUANTILE, "margin": INTERIOR_MARGIN, "min_n": INTERIOR_MIN_N,
        "trusted_quantile": TRUSTED_QUANTILE, "trusted_margin": TRUSTED_MARGIN,
        "types": types,
    }


def containment_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """split → container type → counts, precision and recall of "starts inside".

    ``inferred``: first pickups the inference put inside a container of the type; ``correct``:
    of those, picked up while that container was open. ``positives``: first pickups made while a
    container of the type was the last one opened and still open; ``found``: of those, inferred
    inside exactly that container."""
    c: Counter = Counter()
    for r in rows:
        s, inf, op = r["split"], r["inferred"], r["open"]
        if inf is not None:
            t = inf.split("|", 1)[0]
            c[s, t, "inferred"] += 1
            c[s, t, "correct"] += inf in op
        if op:
            t = op[-1].split("|", 1)[0]
            c[s, t, "positives"] += 1
            c[s, t, "found"] += inf == op[-1]
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for s, t in sorted({k[:2] for k in c}):
        n, ok, pos, found = (c[s, t, k] for k in ("inferred", "correct", "positives", "found"))
        out.setdefault(s, {})[t] = {
            "inferred": n, "correct": ok, "precision": ok / n if n else None,
            "positives": pos, "found": found, "recall": found / pos if pos else None,
        }
    return out


def trusted_types(table: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    """The container types whose precision is at least ``TRUSTED_PRECISION`` on every one of
    train, valid_seen and valid_unseen (a type never inferred on a split is not trusted)."""
    types = {t for by in table.values() for t in by}
    return sorted(t for t in types if all(
        (table.get(s, {}).get(t) or {}).get("precision") is not None
        and table[s][t]["precision"] >= TRUSTED_PRECISION for s in SPLITS))


_LAYOUTS: dict[str, SceneLayout] = {}


def _init(layouts: dict[str, SceneLayout]) -> None:
    _LAYOUTS.clear()
    _LAYOUTS.update(layouts)


def _evidence_item(item: tuple[bytes, str]) -> list[dict[str, Any]]:
    """``pickup_evidence`` of one ingested episode; an episode the replay cannot follow gives none
    (it is quarantined by the replay, with its reason)."""
    try:
        return pickup_evidence(Episode.from_json(item[0]), _LAYOUTS[item[1]])
    except ReplayError:
        return []


def collect_evidence(src, episodes_dir: str | Path, splits, workers: int | None = None,
                     progress: bool = True) -> list[dict[str, Any]]:
    """The first-pickup rows of the splits ingested in ``episodes_dir`` (a replay's ``--out``)."""
    from qagen.plumbing.executor import map_items
    from qagen.sources.ingest import read_episodes

    from .run import layout_of

    out: list[dict[str, Any]] = []
    for split in splits:
        rows = [r for r in read_episodes(episodes_dir, split) if r.status == "ok"]
        layouts = {s: layout_of(src, s) for s in sorted({r.scene for r in rows})}
        got = map_items(_evidence_item, [(r.episode, r.scene) for r in rows], workers=workers,
                        desc=f"containment {split}", progress=progress, initializer=_init,
                        initargs=(layouts,))
        out.extend(x for rs in got for x in rs)
    return out


def fit_and_write(src, work: str | Path, out: str | Path, workers: int | None = None,
                  progress: bool = True) -> dict[str, Any]:
    """Ingest train and the valid splits into ``work``, fit the interiors on train, write them to
    ``out`` (shipped: ``replay/data/interiors.json``) and return them with the containment
    table they give, every split (the valid splits held out)."""
    from qagen.plumbing.fileio import write_json
    from qagen.sources.ingest import ingest

    ingest(src, list(SPLITS), work, progress=progress)
    fit = fit_interiors(collect_evidence(src, work, ["train"], workers, progress))
    write_json(Path(out), fit)
    interiors.cache_clear()
    return fit


__all__ = ["INTERIORS_FILE", "TRUSTED_CONTAINERS", "TRUSTED_PRECISION", "containment_table",
           "fit_interiors", "interiors", "pickup_evidence", "collect_evidence", "fit_and_write",
           "trusted_types"]
