"""Small hand-made ALFRED trajectories (never copies of real ones) for the replay tests.

The room: the agent starts at the origin looking along +z (rotation 0, horizon 30). In front of
it, 1 m ahead, stands a fridge; to its right (+x) a counter top; behind it (-z) a window.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import orjson

from replay.base import SceneLayout

SCENE = "FloorPlan7"
FRIDGE = "Fridge|+00.00|+00.00|+01.00"
COUNTER = "CounterTop|+01.00|+00.90|+00.00"
APPLE = "Apple|+00.00|+00.90|+01.00"  # on a fridge shelf: inside the fridge box
MUG = "Mug|+01.00|+00.90|+00.20"  # on the counter
KNIFE = "Knife|+01.00|+00.91|-00.20"
LAYOUT = SceneLayout(
    SCENE,
    ("Fridge", "CounterTop", "Window", "Apple", "Mug", "Knife"),
    {FRIDGE: (0.0, 0.25, 0.0, 30.0), COUNTER: (0.25, 0.0, 90.0, 30.0)},
)

NAV = {
    "MoveAhead": {"action": "MoveAhead", "forceAction": True, "moveMagnitude": 0.25},
    "RotateLeft": {"action": "RotateLeft", "forceAction": True},
    "RotateRight": {"action": "RotateRight", "forceAction": True},
    "LookDown": {"action": "LookDown", "forceAction": True},
    "LookUp": {"action": "LookUp", "forceAction": True},
}


def low(
    action: str,
    high_idx: int,
    object_id: str | None = None,
    receptacle: str | None = None,
    bbox: list[int] | None = None,
) -> dict[str, Any]:
    if action in NAV:
        return {
            "api_action": dict(NAV[action]),
            "discrete_action": {"action": action, "args": {}},
            "high_idx": high_idx,
        }
    api: dict[str, Any] = {"action": action, "objectId": object_id}
    if receptacle is not None:
        api.update(receptacleObjectId=receptacle, forceAction=True, placeStationary=True)
    return {
        "api_action": api,
        "discrete_action": {"action": action, "args": {"bbox": bbox or [0, 0, 10, 10]}},
        "high_idx": high_idx,
    }


def trajectory(
    lows: list[dict],
    task_id: str = "trial_T0000_hand_000001",
    highs: list[dict] | None = None,
    poses: list[dict] | None = None,
) -> dict[str, Any]:
    n_high = max(a["high_idx"] for a in lows) + 1
    if highs is None:
        highs = [
            {
                "high_idx": i,
                "discrete_action": {"action": "PickupObject", "args": ["x"]},
                "planner_action": {"action": "PickupObject"},
            }
            for i in range(n_high)
        ]
    if poses is None:
        poses = [
            {
                "objectName": "Apple_1a2b3c4d",
                "position": {"x": 0.0, "y": 0.9, "z": 1.0},
                "rotation": {"x": 0, "y": 0, "z": 0},
            },
            {
                "objectName": "Mug_5e6f7a8b",
                "position": {"x": 1.0, "y": 0.9, "z": 0.2},
                "rotation": {"x": 0, "y": 0, "z": 0},
            },
            {
                "objectName": "Knife_9c0d1e2f",
                "position": {"x": 1.0, "y": 0.91, "z": -0.2},
                "rotation": {"x": 0, "y": 0, "z": 0},
            },
        ]
    return {
        "task_id": task_id,
        "task_type": "pick_and_place_simple",
        "pddl_params": {"object_target": "Apple"},
        "scene": {
            "floor_plan": SCENE,
            "scene_num": 7,
            "random_seed": 1,
            "dirty_and_empty": False,
            "init_action": {
                "action": "TeleportFull",
                "x": 0.0,
                "y": 0.9,
                "z": 0.0,
                "rotation": 0,
                "horizon": 30,
                "rotateOnTeleport": True,
            },
            "object_poses": poses,
            "object_toggles": [],
        },
        "plan": {"high_pddl": highs, "low_actions": lows},
        "turk_annotations": {"anns": [{"task_desc": "Do a thing.", "high_descs": ["step"] * n_high}]},
    }


def episode(lows: list[dict], **kw: Any):
    from qagen.sources.episode import parse_episode

    return parse_episode(orjson.dumps(trajectory(lows, **kw)), "valid_seen", "task/trial", "<handmade>")


def write_tree(root: Path, trajs: dict[str, dict[str, bytes | dict]]) -> Path:
    """An unpacked ALFRED tree: ``trajs[split][task_path]`` is a trajectory dict or raw bytes."""
    for split, by_path in trajs.items():
        for task_path, t in by_path.items():
            f = root / "data" / "json_2.1.0" / split / task_path / "traj_data.json"
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(t if isinstance(t, bytes) else orjson.dumps(t))
    lay = root / "gen" / "layouts"
    lay.mkdir(parents=True, exist_ok=True)
    (lay / f"{SCENE}-objects.json").write_bytes(orjson.dumps(list(LAYOUT.object_types)))
    (lay / f"{SCENE}-openable.json").write_bytes(
        orjson.dumps({k: list(v) for k, v in LAYOUT.openable.items()})
    )
    return root


def fetch_apple() -> list[dict]:
    """Open the fridge, take the apple, close it, turn right, put the apple on the counter."""
    return [
        low("OpenObject", 0, FRIDGE),
        low("PickupObject", 0, APPLE, bbox=[100, 100, 140, 140]),
        low("CloseObject", 0, FRIDGE),
        low("RotateRight", 1),
        low("PutObject", 1, APPLE, COUNTER),
        low("RotateLeft", 1),
        low("RotateLeft", 1),
    ]


def variant(t: dict, **changes: Any) -> dict:
    t = copy.deepcopy(t)
    t.update(changes)
    return t
