"""Hand-made episodes and replay tables for the generator tests (no ALFRED data).

``write_replay(dir)`` writes ``episodes/``, ``states/`` and ``scenes/`` tables for three
splits of small kitchen, bathroom and bedroom episodes (scenes numbered by room as AI2-THOR's
are; with ``opens`` the robot opens and shuts the fridges, cabinets, drawers and microwaves it
takes from or puts into), in the layouts ``qagen.sources.ingest`` and the replay stage write, so
``qagen.build`` runs on them as on the real thing. As in a calibrated replay, each episode has
types that came near the view without being visible (``near_objects``) and types without a
known position (``unplaced_types``); the rest of its scene was surely never seen.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import orjson
import pyarrow as pa

from qagen.plumbing.fileio import write_json, write_parquet
from qagen.sources.episode import parse_episode
from qagen.sources.ingest import INGEST_VERSION, IngestRow, episodes_path, episodes_table

ROOMS = {
    "kitchen": ("Apple Bowl Bread ButterKnife Cabinet CounterTop Cup DiningTable Drawer Egg Fork Fridge "
                "GarbageCan Knife Lettuce Microwave Mug Pan Plate Pot Potato SinkBasin Sink Spatula Spoon "
                "StoveBurner Tomato Toaster").split(),
    "bathroom": ("Bathtub BathtubBasin Candle Cloth CounterTop Faucet HandTowel Mirror Plunger SinkBasin "
                 "Sink SoapBar SoapBottle SprayBottle Toilet ToiletPaper Towel TowelHolder").split(),
    "bedroom": "AlarmClock Bed Book CellPhone CD Desk DeskLamp Dresser KeyChain Laptop Pen Pencil Pillow "
               "Shelf SideTable TVStand".split(),
}
MOVABLE = {
    "kitchen": ["Apple", "Bread", "Cup", "Egg", "Fork", "Knife", "Lettuce", "Mug", "Plate", "Potato",
                "Tomato"],
    "bathroom": ["Candle", "Cloth", "SoapBar", "SoapBottle", "SprayBottle", "ToiletPaper"],
    "bedroom": ["AlarmClock", "Book", "CellPhone", "CD", "KeyChain", "Pen", "Pencil", "Pillow"],
}
RECEPS = {
    "kitchen": ["CounterTop", "DiningTable", "Fridge", "Cabinet", "Drawer", "SinkBasin", "Microwave"],
    "bathroom": ["CounterTop", "Toilet", "BathtubBasin", "SinkBasin", "TowelHolder"],
    "bedroom": ["Desk", "Dresser", "Shelf", "SideTable", "Bed", "TVStand"],
}
# The receptacles with a door: with ``opens``, the robot opens one before it reaches in and shuts it after.
DOORS = {"Fridge", "Cabinet", "Drawer", "Microwave"}
FLOOR = {"kitchen": 1, "bathroom": 401, "bedroom": 301}  # two scenes per room type
# Statics the fallback replay lists without a position: never a negative in their own scene.
UNPLACED = {"Cabinet", "Sink", "Mirror", "Shelf"}
_VERBS = ["walk to", "go over to", "head to", "turn and go to", "move to"]


def _oid(t: str, i: int) -> str:
    return f"{t}|+0{i % 10}.00|+00.90|-0{(i * 3) % 10}.50"


def _step(idx, action, args, planner=None):
    pa_ = {"action": action, **(planner or {})}
    if action == "GotoLocation":
        pa_["location"] = f"loc|{idx}|-6|1|30"
    return {"discrete_action": {"action": action, "args": args}, "high_idx": idx, "planner_action": pa_}


def _behind_door(rec: str, i: int, h: int, acts: list, opens: bool) -> list:
    """``acts`` at receptacle ``rec``, opened before them and closed after where it has a door
    (and ``opens``: the expert's OpenObject and CloseObject, as ALFRED records them)."""
    if not opens or rec not in DOORS:
        return acts
    return [("OpenObject", _oid(rec, i), None, h), *acts, ("CloseObject", _oid(rec, i), None, h)]


def make_traj(i: int, split: str, rng: np.random.Generator, opens: bool = False) -> dict:
    room = ["kitchen", "bathroom", "bedroom"][i % 3]
    obj = str(rng.choice(MOVABLE[room]))
    src, dst = (str(x) for x in rng.choice(RECEPS[room], size=2, replace=False))
    heatable = ("Apple", "Bread", "Egg", "Potato", "Tomato", "Mug", "Cup")
    heat = room == "kitchen" and i % 2 == 0 and obj in heatable
    steps = [("GotoLocation", [src.lower()]), ("PickupObject", [obj.lower()])]
    lows = [("MoveAhead", None, None, 0), *_behind_door(src, i, 1, [("PickupObject", _oid(obj, i), None, 1)],
                                                         opens)]
    if heat:
        steps += [("GotoLocation", ["microwave"]), ("HeatObject", [obj.lower()])]
        oven = _oid("Microwave", i)
        lows += [("MoveAhead", None, None, 2), *_behind_door("Microwave", i, 3, [
            ("PutObject", _oid(obj, i), oven, 3), ("ToggleObjectOn", oven, None, 3),
            ("PickupObject", _oid(obj, i), None, 3)], opens)]
    steps += [("GotoLocation", [dst.lower()]), ("PutObject", [obj.lower(), dst.lower()])]
    n = len(steps)
    lows += [("MoveAhead", None, None, n - 2),
             *_behind_door(dst, i, n - 1, [("PutObject", _oid(obj, i), _oid(dst, i), n - 1)], opens)]
    high = [_step(k, a, args) for k, (a, args) in enumerate(steps)] + [_step(n, "NoOp", [])]
    low = []
    for a, oid, rid, h in lows:
        api = {"action": a}
        if oid:
            api["objectId"] = oid
        if rid:
            api["receptacleObjectId"] = rid
        low.append({"api_action": api, "discrete_action": {"action": a, "args": {}}, "high_idx": h})
    words = {t: "".join(" " + c.lower() if c.isupper() and j else c.lower() for j, c in enumerate(t))
             for t in (obj, src, dst)}

    def sentence(k, a, args, v):
        if a == "GotoLocation":
            return f"{_VERBS[(v + k) % len(_VERBS)].capitalize()} the {args[0]}."
        if a == "PickupObject":
            return f"Pick up the {words[obj]}{' there' if v else ''}."
        if a == "HeatObject":
            return f"Heat the {words[obj]} in the microwave{' for a bit' if v else ''}."
        return f"Put the {words[obj]} on the {args[1]}{' carefully' if v == 2 else ''}."

    anns = []
    for v in range(3):
        descs = [sentence(k, a, args, v + i) for k, (a, args) in enumerate(steps)]
        if v == 2 and i % 5 == 0:
            descs = descs[:-1]  # a short annotation: not used for step-aligned questions
        anns.append({"task_desc": f"Move the {words[obj]} to the {words[dst]}{'.' if v else ''}",
                     "high_descs": descs})
    return {
        "task_id": f"trial_T{ {'train': 1, 'valid_seen': 2, 'valid_unseen': 3}[split]}{i:04d}",
        "task_type": "pick_heat_then_place_in_recep" if heat else "pick_and_place_simple",
        "pddl_params": {"object_target": obj, "parent_target": dst},
        "scene": {"floor_plan": f"FloorPlan{FLOOR[room] + i % 2}", "scene_num": FLOOR[room] + i % 2,
                  "init_action": {"x": 0.0, "y": 0.9, "z": 0.0, "rotation": 0, "horizon": 30},
                  "object_poses": [], "object_toggles": [], "dirty_and_empty": False, "random_seed": i},
        "plan": {"high_pddl": high, "low_actions": low},
        "turk_annotations": {"anns": anns},
    }, room, (obj, src, dst)


def write_replay(root: Path, sizes: dict[str, int] | None = None, seed: int = 0, opens: bool = False) -> Path:
    sizes = sizes or {"train": 60, "valid_seen": 15, "valid_unseen": 15}
    root.mkdir(parents=True, exist_ok=True)
    for split, n in sizes.items():
        rng = np.random.default_rng([seed, len(split), n])
        near_rng = np.random.default_rng([seed, len(split), n, 1])  # the draws above stay as they were
        rows, states, scenes = [], [], []
        for i in range(n):
            traj, room, used = make_traj(i, split, rng, opens)
            tp = f"task-{i:03d}/{traj['task_id']}"
            ep = parse_episode(orjson.dumps(traj), split, tp, f"synthetic:{tp}")
            rows.append(IngestRow(ep.episode_id, split, tp, ep.scene, "ok", "", ep.source, ep.to_json()))
            inventory = sorted(t for t in ROOMS[room] if t in used or rng.random() < 0.85)
            seen = sorted(set(used) | {t for t in inventory if rng.random() < 0.5})
            near = sorted(set(seen) | {t for t in inventory if near_rng.random() < 0.3})
            # One state a low action is executed from, then the final one (the replay's indexing);
            # each type seen at some states, every one of them at the last.
            lows = traj["plan"]["low_actions"]
            last = len(lows)
            for k in range(last + 1):
                vis = sorted({t for t in seen if (len(t) + k) % 3 != 0 or t in used}) if k < last else seen
                low = lows[min(k, last - 1)]
                states.append({"episode_id": ep.episode_id, "split": split, "state_idx": k,
                               "high_idx": low["high_idx"], "action": low["api_action"]["action"] if k < last
                               else "End", "x": 0.0, "y": 0.9, "z": 0.25 * k, "rotation": 0.0,
                               "horizon": 30.0, "visible_object_ids": [_oid(t, i) for t in vis],
                               "visible_types": vis,
                               "near_objects": [_oid(t, i) for t in near] if k == 1 else []})
            scenes.append({"episode_id": ep.episode_id, "split": split, "task_path": tp, "scene": ep.scene,
                           "object_types": inventory, "backend": "synthetic", "status": "ok", "reason": "",
                           "unplaced_types": sorted(UNPLACED & set(inventory))})
        rows.sort(key=lambda r: r.task_path)
        write_parquet(episodes_path(root, split), episodes_table(rows))
        write_json(episodes_path(root, split).with_suffix(".json"),
                   {"ingest_version": INGEST_VERSION, "inputs": {f"synthetic_{split}": "0" * 64}})
        write_parquet(root / "states" / f"{split}.parquet", pa.Table.from_pylist(states))
        write_json(root / "states" / f"{split}.json", {"replay_version": "synthetic", "backend": "synthetic"})
        write_parquet(root / "scenes" / f"{split}.parquet", pa.Table.from_pylist(scenes))
    return root


def fitted(root: Path):
    """A synthetic replay loaded as the build would: its splits, the priors fitted on its train
    split, and each split's sentence pools per room type."""
    from qagen.corpus.load import load_split
    from qagen.corpus.prior_fit import compute_priors
    from qagen.corpus.questions.actions import room_pools

    splits = {s: load_split(root, s) for s in ("train", "valid_seen", "valid_unseen")}
    tr = splits["train"].usable
    pri = compute_priors([f for _, _, f in tr], {e.episode_id: v for e, v, _ in tr})
    pools = {s: room_pools(f for _, _, f in se.usable) for s, se in splits.items()}
    return splits, pri, pools
