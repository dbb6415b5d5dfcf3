"""A tiny hand-made release + replay states table for the trainer tests (no ALFRED data).

Answers agree with the states: "did you see a X?" is "yes" exactly when X is in some
state's ``visible_types``, so features carry the information the questions ask about.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from qagen.plumbing.fileio import write_json, write_parquet
from qagen.plumbing.schema import CATEGORY, QA_ARROW_SCHEMA

TYPES = ("Apple", "Mug", "Knife", "Bowl", "Fridge", "Table", "Lettuce", "Pan")
ACTIONS = ("MoveAhead", "RotateLeft", "PickupObject", "PutObject", "OpenObject")


def _row(split, ep, qtype, k, question, answer, ann=-1, objects=()):
    return {
        "question_id": f"{ep}/{qtype}/{k:02d}" if ep else f"ood/{qtype}/{k:02d}",
        "split": split,
        "episode_id": ep,
        "task_path": f"pick_and_place_simple-X-None-Y-1/{ep}" if ep else "",
        "scene": "FloorPlan1" if ep else "",
        "task_type": "pick_and_place_simple",
        "qtype": qtype,
        "category": CATEGORY[qtype],
        "question": question,
        "answer": answer,
        "choices": [],
        "objects": list(objects),
        "high_idx": -1,
        "annotation_idx": ann,
    }


def _episode(split: str, i: int, rng: np.random.Generator):
    ep = f"trial_{split}_{i:03d}"
    n_states = int(rng.integers(3, 40))
    states, seen = [], set()
    for k in range(n_states):
        vis = sorted(str(t) for t in rng.choice(TYPES, size=int(rng.integers(0, 3)), replace=False))
        seen.update(vis)
        act = "End" if k == n_states - 1 else str(rng.choice(ACTIONS))
        states.append(
            {
                "episode_id": ep,
                "split": split,
                "state_idx": k,
                "high_idx": k // 5,
                "action": act,
                "x": 0.0,
                "y": 0.9,
                "z": 0.25 * k,
                "rotation": 0.0,
                "horizon": 30.0,
                "visible_object_ids": [f"{t}|+00.00|+00.00|+00.00" for t in vis],
                "visible_types": vis,
            }
        )
    rows = []
    for k, t in enumerate(TYPES[:4]):
        rows.append(
            _row(split, ep, "object_yes_no", k, f"Did you see a {t.lower()}?", "yes" if t in seen else "no",
                 objects=(t,))
        )
    a, b = (str(x) for x in rng.choice(TYPES, size=2, replace=False))
    rows.append(
        _row(
            split,
            ep,
            "object_either_or",
            0,
            f"Did you see a {a.lower()} or a {b.lower()}?",
            a.lower() if a in seen else b.lower(),
            objects=(a, b),
        )
    )
    picked = any(s["action"] == "PickupObject" for s in states)
    rows.append(
        _row(split, ep, "simple_action_yes_no", 0, "Did you pick something up?", "yes" if picked else "no")
    )
    first = sorted(seen)[0].lower() if seen else "nothing"
    rows.append(
        _row(
            split,
            ep,
            "simple_just_after",
            0,
            "What did you do just after you walked?",
            f"picked up the {first}",
        )
    )
    for ann in range(2):
        rows.append(
            _row(split, ep, "short_summary", ann, "Summarize what you did.", f"Put the {first} away.", ann)
        )
        rows.append(
            _row(
                split,
                ep,
                "long_summary",
                ann,
                "Describe step by step what you did.",
                f"Walk to the table. Pick up the {first}. Walk to the fridge.",
                ann,
            )
        )
    return ep, rows, states


def write_corpus(root: Path, episodes: dict[str, int] | None = None, seed: int = 0) -> tuple[Path, Path]:
    """Write ``root/release`` (shards, manifest, holdout.json) and ``root/replay/states``."""
    episodes = episodes or {"train": 8, "valid_seen": 3, "valid_unseen": 3}
    release, replay = root / "release", root / "replay"
    shards, held = [], {}
    for split, n in episodes.items():
        rng = np.random.default_rng([seed, len(split)])
        eps, rows, states = [], [], []
        for i in range(n):
            ep, r, s = _episode(split, i, rng)
            eps.append(ep)
            rows += r
            states += s
        rel = f"{split}/part-00000.parquet"
        write_parquet(release / rel, pa.Table.from_pylist(rows, schema=QA_ARROW_SCHEMA))
        shards.append({"path": rel, "split": split, "rows": len(rows), "sha256": ""})
        write_parquet(replay / "states" / f"{split}.parquet", pa.Table.from_pylist(states))
        held[split] = eps[:1]
    ood = [_row("ood", "", "ood_extraordinary", k, "Did you see a dragon?", "no") for k in range(3)]
    write_parquet(release / "ood/part-00000.parquet", pa.Table.from_pylist(ood, schema=QA_ARROW_SCHEMA))
    shards.append({"path": "ood/part-00000.parquet", "split": "ood", "rows": len(ood), "sha256": ""})
    splits = {s["split"]: {"rows": s["rows"]} for s in shards}  # what a release manifest lists per split
    write_json(release / "manifest.json", {"schema_version": "1.0", "splits": splits, "shards": shards})
    write_json(
        release / "holdout.json",
        {"sets": [{"id": 0, "types": ["Apple"], "words": ["apple"], "episodes": held}]},
    )
    return release, replay


def _instance_states(states: list[dict], rng: np.random.Generator) -> None:
    """Give each visible type of ``states`` one to three instances (ids ``Type|n``), each in view
    in some of the states its type is, so that counting has something to count."""
    n_of = {t: int(rng.integers(1, 4)) for t in TYPES}
    for s in states:
        ids = []
        for t in s["visible_types"]:
            k = int(rng.integers(0, n_of[t]))
            ids += [f"{t}|{j}" for j in range(k + 1)]
        s["visible_object_ids"] = ids


def _extended_rows(split: str, ep: str, states: list[dict]) -> list[dict]:
    """Rows of the six extended types, each answered from ``states`` the way the frames say it:
    counts from the distinct instances in view, orders from first sights."""
    first: dict[str, int] = {}
    ids: dict[str, set[str]] = {}
    for s in states:
        for i in s["visible_object_ids"]:
            t = i.split("|")[0]
            first.setdefault(t, s["state_idx"])
            ids.setdefault(t, set()).add(i)
    pick = next((s["state_idx"] for s in states if s["action"] == "PickupObject"), len(states))
    seen = sorted(first, key=lambda t: (first[t], t))
    rows = []

    def add(qtype: str, k: int, q: str, a: str, objects=()):
        r = _row(split, ep, "object_yes_no", k, q, a, objects=objects)
        qid = f"{ep}/{qtype}/{k:02d}"
        rows.append({**r, "question_id": qid, "qtype": qtype, "category": CATEGORY_EXT[qtype]})

    for k, t in enumerate(TYPES[:4]):
        add("count", k, f"how many {t.lower()}s did you see?", str(len(ids.get(t, ()))), (t,))
        add("seen_by", k, f"had you seen a {t.lower()} before you pick up something?",
            "yes" if first.get(t, 1 << 30) < pick else "no", (t,))
        add("object_state_yes_no", k, f"did you heat the {t.lower()}?", "yes" if t in first else "no", (t,))
    if len(seen) >= 2:
        a, b = seen[0].lower(), seen[-1].lower()
        add("order_yes_no", 0, f"did you see {a} before you see {b}?", "yes")
        add("order_yes_no", 1, f"did you see {b} before you see {a}?", "no")
        add("order_either_or", 0, f"which did you do first, see {min(a, b)} or see {max(a, b)}?", f"see {a}")
    if seen:
        add("take_out", 0, "what did you take out of the fridge?", f"a {seen[0].lower()}", (seen[0],))
    return rows


# the extended types' categories, as their records give them (qagen.corpus.extended)
CATEGORY_EXT = {"order_yes_no": "temporal", "order_either_or": "temporal", "count": "object",
                "object_state_yes_no": "action", "take_out": "action", "seen_by": "temporal"}


def write_extended_corpus(root: Path, seed: int = 0) -> tuple[Path, Path, Path]:
    """:func:`write_corpus`'s release and replay, the replay's states with several instances per
    type, and ``root/ext/extended``: a folder of the extended config (manifest ``"config":
    "extended"``) with rows of the six types for every episode, answered from those states."""
    release, replay = write_corpus(root, seed=seed)
    folder = root / "ext" / "extended"
    shards = []
    for split in ("train", "valid_seen", "valid_unseen"):
        path = replay / "states" / f"{split}.parquet"
        states = pq.read_table(path).to_pylist()
        rng = np.random.default_rng([seed, 7, len(split)])
        by_ep: dict[str, list[dict]] = {}
        for s in states:
            by_ep.setdefault(s["episode_id"], []).append(s)
        rows = []
        for ep in sorted(by_ep):
            _instance_states(by_ep[ep], rng)
            rows += _extended_rows(split, ep, by_ep[ep])
        write_parquet(path, pa.Table.from_pylist([s for ep in sorted(by_ep) for s in by_ep[ep]]))
        rel = f"{split}/part-00000.parquet"
        write_parquet(folder / rel, pa.Table.from_pylist(rows, schema=QA_ARROW_SCHEMA))
        shards.append({"path": rel, "split": split, "rows": len(rows), "sha256": ""})
    splits = {s["split"]: {"rows": s["rows"]} for s in shards}
    write_json(folder / "manifest.json", {"schema_version": "1.0", "config": "extended", "splits": splits,
                                          "shards": shards})
    return release, replay, folder
