"""A hand-made episode and a fake AI2-THOR 2.1.0 controller for the thor and cache backend tests.

The fake records every call and answers with metadata shaped like 2.1.0's: the agent pose
follows the actions it is sent (teleports, 0.25 m moves, 90-degree turns), and which objects
are visible in each state is scripted by the test, so the backend's rows can be checked
against what the "simulator" said.
"""

from __future__ import annotations

import copy
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qagen.sources.episode import Episode, parse_episode

APPLE = "Apple|-01.50|+00.90|+01.00"
APPLE_SLICE = "Apple|-01.50|+00.90|+01.00|AppleSliced_1"
KNIFE = "Knife|-01.20|+00.90|+01.10"
FRIDGE = "Fridge|-02.00|+00.00|+01.50"
TABLE = "DiningTable|-01.40|+00.00|+01.00"
LAMP = "DeskLamp|+00.50|+00.70|+02.00"


def _low(action: str, high_idx: int, **api: Any) -> dict[str, Any]:
    return {"api_action": {"action": action, **api}, "high_idx": high_idx, "discrete_action": {"args": {}}}


def episode_dict(task_id: str = "trial_T20200101_000000_000001", **scene_over: Any) -> dict[str, Any]:
    """A small traj_data.json: look, walk, pick up a knife, slice the apple, put the knife in the fridge."""
    scene = {
        "floor_plan": "FloorPlan7",
        "scene_num": 7,
        "init_action": {
            "action": "TeleportFull", "horizon": 30, "rotateOnTeleport": True, "rotation": 270,
            "x": -1.0, "y": 0.9009992, "z": 1.0,
        },
        "object_poses": [
            {"objectName": "Apple_1a2b", "position": {"x": -1.5, "y": 0.9, "z": 1.0},
             "rotation": {"x": 0.0, "y": 90.0, "z": 0.0}},
            {"objectName": "Knife_3c4d", "position": {"x": -1.2, "y": 0.9, "z": 1.1},
             "rotation": {"x": 0.0, "y": 0.0, "z": 0.0}},
        ],
        "object_toggles": [{"isOn": False, "objectType": "DeskLamp"}],
        "dirty_and_empty": True,
        "random_seed": 42,
    }
    scene.update(scene_over)
    return {
        "task_id": task_id,
        "task_type": "pick_and_place_simple",
        "pddl_params": {"object_target": "Knife", "parent_target": "Fridge"},
        "scene": scene,
        "plan": {
            "high_pddl": [
                {"high_idx": 0, "discrete_action": {"action": "GotoLocation", "args": ["diningtable"]},
                 "planner_action": {"action": "GotoLocation", "location": "loc|-5|4|0|45"}},
                {"high_idx": 1, "discrete_action": {"action": "PickupObject", "args": ["knife"]},
                 "planner_action": {"action": "PickupObject", "objectId": KNIFE}},
                {"high_idx": 2, "discrete_action": {"action": "SliceObject", "args": ["apple"]},
                 "planner_action": {"action": "SliceObject", "objectId": APPLE}},
                {"high_idx": 3, "discrete_action": {"action": "PutObject", "args": ["knife", "fridge"]},
                 "planner_action": {"action": "PutObject", "objectId": KNIFE, "receptacleObjectId": FRIDGE}},
                {"high_idx": 4, "discrete_action": {"action": "NoOp", "args": []}, "planner_action": {}},
            ],
            "low_actions": [
                _low("LookDown", 0, forceAction=True),
                _low("MoveAhead", 0, forceAction=True, moveMagnitude=0.25),
                _low("RotateRight", 0, forceAction=True),
                _low("PickupObject", 1, objectId=KNIFE, forceAction=True),
                _low("SliceObject", 2, objectId=APPLE, forceAction=True),
                _low("OpenObject", 3, objectId=FRIDGE, forceAction=True),
                _low("PutObject", 3, objectId=KNIFE, receptacleObjectId=FRIDGE, placeStationary=True,
                     forceAction=True, coordinateReceptacleObjectId=[1.0, 2.0], forceVisible=True),
                _low("LookUp", 3, forceAction=True),
            ],
        },
        "turk_annotations": {"anns": [{"task_desc": "Put a knife in the fridge.", "high_descs": ["a", "b"]}]},
    }


def make_episode(split: str = "valid_seen", **kw: Any) -> Episode:
    d = episode_dict(**kw)
    return parse_episode(d, split, f"pick_and_place_simple-Knife-None-Fridge-7/{d['task_id']}", "test.json")


def _obj(oid: str, **kw: Any) -> dict[str, Any]:
    base = {
        "objectId": oid,
        "objectType": oid.split("|")[-1].split("_")[0] if oid.count("|") > 3 else oid.split("|")[0],
        "name": oid.split("|")[0] + "_x",
        "visible": False,
        "distance": 1.0,
        "position": {"x": 0.5, "y": 0.9, "z": 1.0},
        "rotation": {"x": 0.0, "y": 0.0, "z": 0.0},
        "isOpen": False,
        "isToggled": False,
        "isPickedUp": False,
        "isSliced": False,
        "isDirty": False,
        "dirtyable": False,
        "isCooked": False,
        "isFilledWithLiquid": False,
        "ObjectTemperature": "RoomTemp",
        "parentReceptacles": [TABLE],
        "receptacleObjectIds": [],
    }
    base.update(kw)
    return base


@dataclass
class Event:
    metadata: dict[str, Any]


class Fired:
    """How often each fault has fired; kept in files when ``root`` is given, so it outlives a player."""

    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root is not None else None
        self.counts: dict[int, int] = {}

    def get(self, i: int) -> int:
        if self.root is None:
            return self.counts.get(i, 0)
        f = self.root / f"fault-{i}"
        return int(f.read_text()) if f.exists() else 0

    def add(self, i: int) -> None:
        if self.root is None:
            self.counts[i] = self.get(i) + 1
        else:
            self.root.mkdir(parents=True, exist_ok=True)
            (self.root / f"fault-{i}").write_text(str(self.get(i) + 1))


class FakeController:
    """Records calls; answers with scripted 2.1.0-style metadata.

    ``visible[k]`` lists the objects visible in state k (state 0 = after the init teleport).
    ``fail_at`` makes the step that leads to that state fail; ``reject_at`` makes it raise
    the ValueError 2.1.0 raises for an InvalidAction. ``faults`` are ``{"action", "kind", "times"}``:
    the named action fails (``fail``), blocks (``hang``), ends the player process (``crash``, for
    the subprocess player), succeeds after 0.3 s (``slow``) or, for a move, succeeds without moving
    (``still``); each fires on every such call until it has fired ``times`` times (counted in
    ``fired``, which may outlive this fake).
    ``extra`` adds object rows (e.g. a faucet and a sink basin).
    """

    def __init__(
        self,
        visible: list[list[str]] | None,
        fail_at: int | None = None,
        reject_at: int | None = None,
        faults: list[dict[str, Any]] | None = None,
        fired: Fired | None = None,
        extra: list[dict[str, Any]] | None = None,
    ):
        self.visible = visible
        self.fail_at = fail_at
        self.reject_at = reject_at
        self.faults = faults or []
        self.fired = fired or Fired()
        self.extra = extra or []
        self.release = threading.Event()  # ends a "hang" of the in-process fake early
        self.hang_s = 60.0
        self.calls: list[tuple] = []
        self._fresh()

    def _fresh(self) -> None:
        self.state = -1  # becomes 0 at the init_action teleport
        self.pose = {"x": 0.0, "y": 0.9, "z": 0.0, "rotation": 0.0, "horizon": 0.0}
        self.objects = {o["objectId"]: o for o in (
            _obj(APPLE, position={"x": -1.5, "y": 0.9, "z": 1.0}),
            _obj(KNIFE, position={"x": -1.2, "y": 0.9, "z": 1.1}),
            _obj(FRIDGE, parentReceptacles=None, position={"x": -2.0, "y": 0.0, "z": 1.5}),
            _obj(TABLE, parentReceptacles=None, receptacleObjectIds=[APPLE, KNIFE]),
            _obj(LAMP, parentReceptacles=None, isToggled=True),
            *copy.deepcopy(self.extra),
        )}

    def reset(self, scene: str) -> Event:
        self.calls.append(("reset", scene))
        self._fresh()
        return Event(self._meta(True, ""))

    def stop(self) -> None:
        self.calls.append(("stop",))

    def _fault(self, name: str) -> str | None:
        for i, f in enumerate(self.faults):
            if f["action"] == name and (f.get("times") is None or self.fired.get(i) < f["times"]):
                self.fired.add(i)
                return f["kind"]
        return None

    def step(self, action: dict[str, Any]) -> Event:
        self.calls.append(("step", copy.deepcopy(action)))
        name = action["action"]
        fault = self._fault(name)
        if fault == "hang":
            self.release.wait(self.hang_s)
        if fault == "crash":
            os._exit(3)  # only ever asked of the subprocess player
        if fault == "slow":
            time.sleep(0.3)
        if fault == "fail":
            return Event(self._meta(False, f"{name} failed (fault)"))
        if name == "TeleportFull":
            self.pose.update(x=action["x"], y=action["y"], z=action["z"], horizon=action["horizon"],
                             rotation=action["rotation"])
            if action.get("rotateOnTeleport"):
                self.state = 0
                ok = self.fail_at != 0
                return Event(self._meta(ok, "" if ok else "TeleportFull blocked"))
        if self.state < 0 or name in ("Pass", "CleanObject"):
            if name == "CleanObject":
                self.objects[action["objectId"]]["isDirty"] = False
            return Event(self._meta(True, ""))  # restore steps, ALFRED's faucet post-processing
        self.state += 1
        if self.state == self.reject_at:
            raise ValueError(f"InvalidAction: {name} is not a valid action")
        if self.state == self.fail_at:
            self.state -= 1
            return Event(self._meta(False, f"{name} blocked"))
        if fault != "still":
            self._apply(name, action)
        return Event(self._meta(True, ""))

    def _apply(self, name: str, action: dict[str, Any]) -> None:
        p = self.pose
        if name == "MoveAhead":
            p["x"] += 0.25 * math.sin(math.radians(p["rotation"]))
            p["z"] += 0.25 * math.cos(math.radians(p["rotation"]))
        elif name in ("RotateLeft", "RotateRight"):
            p["rotation"] = (p["rotation"] + (90.0 if name == "RotateRight" else -90.0)) % 360.0
        elif name == "PickupObject":
            o = self.objects[action["objectId"]]
            o.update(isPickedUp=True, parentReceptacles=None)
        elif name == "SliceObject":
            # 2.1.0 replaces a sliced object by its slices.
            del self.objects[action["objectId"]]
            self.objects[APPLE_SLICE] = _obj(APPLE_SLICE, isSliced=True)
        elif name == "OpenObject":
            self.objects[action["objectId"]]["isOpen"] = True
        elif name in ("ToggleObjectOn", "ToggleObjectOff"):
            self.objects[action["objectId"]]["isToggled"] = name == "ToggleObjectOn"
        elif name == "PutObject":
            recep = [action["receptacleObjectId"]]
            self.objects[action["objectId"]].update(isPickedUp=False, parentReceptacles=recep)

    def _meta(self, success: bool, error: str) -> dict[str, Any]:
        if self.visible is None:  # everything in view
            vis = set(self.objects)
        else:
            vis = set(self.visible[self.state]) if 0 <= self.state < len(self.visible) else set()
        objs = [dict(o, visible=o["objectId"] in vis) for o in self.objects.values()]
        return {
            "lastActionSuccess": success,
            "errorMessage": error,
            "agent": {
                "position": {"x": self.pose["x"], "y": self.pose["y"], "z": self.pose["z"]},
                "rotation": {"x": 0.0, "y": self.pose["rotation"], "z": 0.0},
                "cameraHorizon": self.pose["horizon"],
            },
            "objects": objs,
        }


# Visible objects per state, deliberately unsorted (the backend sorts). 9 states for 8 low actions.
VISIBLE = [
    [TABLE, APPLE],
    [KNIFE, APPLE, TABLE],
    [KNIFE, APPLE, TABLE],
    [FRIDGE, KNIFE],  # every interaction's target is visible in the state it runs from
    [KNIFE, APPLE],
    [APPLE_SLICE, TABLE, FRIDGE],
    [FRIDGE],
    [FRIDGE, KNIFE],
    [],
]
