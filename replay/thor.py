"""The ``thor`` backend: replay episodes in the real AI2-THOR 2.1.0, the version ALFRED recorded.

Each episode is restored the way ALFRED's own replay does it (``env/thor_env.py``
``reset``/``restore_scene`` and ``gen/scripts/augment_trajectories.py``): reset the scene,
``Initialize`` (twice) with ALFRED's constants, ``SetObjectToggles``, the dirty-and-empty state
changes, ``SetObjectPoses``, then the recorded ``init_action``. Each low action is then sent
with the keys ALFRED keeps; LookUp/LookDown go through ALFRED's 15-degree ``TeleportFull``
(``ThorEnv.look_angle``) because the 2.1.0 simulator's own Look* actions tilt by 30; a faucet
turned on is followed by ALFRED's ``Pass`` + ``CleanObject`` (``ThorEnv.check_clean``).

Beyond ALFRED, every restore call's success, each GotoLocation's end pose against the planner's
location and each interaction target's visibility are checked; an episode failing one is
quarantined with the step (docs/replay-backends.md lists the sequence with its source lines).
A crashed or hung player (``replay.thor_player``) is restarted and the episode retried once.

Per state the backend records the agent pose and the objects whose metadata says
``visible``; optionally it dumps that metadata (``replay.cache``) so a machine without a
simulator can rebuild the same tables. Needs the ``thor`` extra and an X display (or a
local Unity build); without them it fails at once, saying what is missing.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from qagen.sources.episode import INTERACT_ACTIONS, Episode, LowAction

from .base import BackendUnavailable, EpisodeReplay, ReplayError, SceneLayout
from .cache import compact_state, make_dump, replay_from_dump, write_dump
from .thor_player import Player, PlayerFailure, package_problem

AI2THOR_VERSION = "2.1.0"
WERKZEUG_VERSION = "2.0.3"  # newer Werkzeug/Flask break the 2.1.0 Unity socket
BUILD = "thor-201909061227-Linux64"  # what ai2thor 2.1.0 downloads at first start
QUALITY = "MediumCloseFitShadows"  # ALFRED's ThorEnv default
SCREEN = 300  # ALFRED's DETECTION_SCREEN_WIDTH/HEIGHT
ALFRED_KEYS = ("action", "objectId", "receptacleObjectId", "placeStationary", "forceAction")
HORIZON_STEP = 15.0  # ALFRED's AGENT_HORIZON_ADJ

# ALFRED's gen/constants.py: AGENT_STEP_SIZE / RECORD_SMOOTHING_FACTOR = 0.25, CAMERA_HEIGHT_OFFSET,
# every RENDER_* on, VISIBILITY_DISTANCE. The object image matters beyond pictures: the 2.1.0
# controller refuses an Open/CloseObject whose target is missing from its instance detections.
INITIALIZE = {
    "action": "Initialize",
    "gridSize": 0.25,
    "cameraY": 0.75,
    "renderImage": True,
    "renderDepthImage": True,
    "renderClassImage": True,
    "renderObjectImage": True,
    "visibility_distance": 1.5,  # ALFRED's spelling; 1.5 is also the 2.1.0 agent's default
    "makeAgentsVisible": False,
}
# ThorEnv.look_angle renders the tilted frame with ALFRED's DEFAULT_RENDER_SETTINGS (depth off in the
# 2.1.0-era env/thor_env.py; only what is drawn for that frame depends on these).
LOOK_RENDER = {
    "tempRenderChange": True,
    "renderNormalsImage": False,
    "renderImage": True,
    "renderClassImage": False,
    "renderObjectImage": False,
    "renderDepthImage": False,
}
VISIBILITY_ENV = "AI2THOR_VISIBILITY_DISTANCE"  # 2.1.0's step() copies it into every action
DEFAULT_TIMEOUT = 10.0  # s per action; a scene reset gets RESET_FACTOR times that
POSE_TOL = {"xz": 0.05, "deg": 1.0}  # end of a GotoLocation vs the planner's loc (0.25 m grid, 15/90 deg)


def _plain(v: Any) -> Any:
    """Plain JSON values only: the 2.1.0 server encodes numpy scalars with the removed ``np.asscalar``."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def _pose_of(episode_init: dict[str, Any]) -> dict[str, Any]:
    # Every ALFRED init_action is a TeleportFull with rotateOnTeleport; Episode keeps its numbers.
    ia = episode_init
    return {
        "action": "TeleportFull",
        "horizon": float(ia["horizon"]),
        "rotateOnTeleport": True,
        "rotation": float(ia["rotation"]),
        "x": float(ia["x"]),
        "y": float(ia["y"]),
        "z": float(ia["z"]),
    }


def restore_calls(episode: Episode) -> list[tuple[str, dict[str, Any]]]:
    """The steps that follow ``controller.reset(scene)``, each with the episode field it restores.

    ALFRED sends ``Initialize`` twice: once in ``ThorEnv.reset``, once in ``restore_scene``.
    """
    calls: list[tuple[str, dict[str, Any]]] = [("scene", dict(INITIALIZE)), ("scene", dict(INITIALIZE))]
    if episode.object_toggles:
        toggles = [dict(t) for t in episode.object_toggles]
        calls.append(("scene.object_toggles", {"action": "SetObjectToggles", "objectToggles": toggles}))
    if episode.dirty_and_empty:
        for change, force in (("CanBeDirty", True), ("CanBeFilled", False)):
            call = {"action": "SetStateOfAllObjects", "StateChange": change, "forceAction": force}
            calls.append(("scene.dirty_and_empty", call))
    poses = [
        {
            "objectName": p.name,
            "position": {"x": float(p.x), "y": float(p.y), "z": float(p.z)},
            "rotation": {"x": float(p.rx), "y": float(p.ry), "z": float(p.rz)},
        }
        for p in episode.object_poses
    ]
    calls.append(("scene.object_poses", {"action": "SetObjectPoses", "objectPoses": poses}))
    calls.append(("scene.init_action", _pose_of(episode.init_action)))
    return [(where, _plain(c)) for where, c in calls]


def action_call(low: LowAction, metadata: dict[str, Any]) -> dict[str, Any]:
    """The step dict for one low action, given the metadata of the state it starts from."""
    if low.action in ("LookUp", "LookDown"):
        agent = metadata["agent"]
        angle = -HORIZON_STEP if low.action == "LookUp" else HORIZON_STEP
        pos = agent["position"]
        # np.round, as ThorEnv.look_angle does, so the teleport targets are the same floats.
        return {
            "action": "TeleportFull",
            "rotation": float(np.round(agent["rotation"]["y"], 4)),
            "x": float(pos["x"]),
            "z": float(pos["z"]),
            "y": float(pos["y"]),
            "horizon": float(np.round(agent["cameraHorizon"] + angle, 3)),
            **LOOK_RENDER,
        }
    return _plain({k: low.api[k] for k in ALFRED_KEYS if k in low.api})


def _pose(meta: dict[str, Any]) -> tuple[float, float, float, float]:
    a = meta["agent"]
    return (
        float(a["position"]["x"]),
        float(a["position"]["z"]),
        float(a["rotation"]["y"]),
        float(a["cameraHorizon"]),
    )


def _planner_pose(location: str) -> tuple[float, float, float, float]:
    _, x, z, rot, hor = location.split("|")  # loc|x|z|rot|horizon, x/z in 0.25 m, rot in quarter turns
    return (int(x) * 0.25, int(z) * 0.25, int(rot) * 90.0, float(hor))


def _fmt(p: tuple[float, float, float, float]) -> str:
    return f"x={p[0]:.2f} z={p[1]:.2f} rotation={p[2]:.0f} horizon={p[3]:.0f}"


def _off(got: tuple[float, ...], want: tuple[float, ...]) -> bool:
    turn = abs((got[2] - want[2] + 180.0) % 360.0 - 180.0)
    return (
        abs(got[0] - want[0]) > POSE_TOL["xz"]
        or abs(got[1] - want[1]) > POSE_TOL["xz"]
        or turn > POSE_TOL["deg"]
        or abs(got[3] - want[3]) > POSE_TOL["deg"]
    )


def _goto_ends(episode: Episode) -> dict[int, Any]:
    """Low-action index ending each GotoLocation step → that step (whose planner pose must be reached)."""
    last: dict[int, int] = {}
    for low in episode.low_actions:
        last[low.high_idx] = low.idx
    return {
        last[h.high_idx]: h for h in episode.high_pddl if h.action == "GotoLocation" and h.high_idx in last
    }


def _visible(meta: dict[str, Any]) -> set[str]:
    return {o["objectId"] for o in meta["objects"] if o.get("visible")}


def _failed(meta: dict[str, Any]) -> bool:
    return not meta.get("lastActionSuccess", False)


class ThorBackend:
    """Replays episodes in AI2-THOR 2.1.0 (see the module docstring).

    ``controller`` injects a ready controller (the caller's: never stopped or restarted here);
    ``controller_factory`` makes one whenever a player is needed (first use, after a crash).
    """

    name = "thor"

    @classmethod
    def available(
        cls, x_display: str | None = None, local_executable_path: str | os.PathLike | None = None, **_: Any
    ) -> tuple[bool, str]:
        problem = package_problem(AI2THOR_VERSION, WERKZEUG_VERSION)
        if problem:
            return False, problem
        if VISIBILITY_ENV in os.environ:
            return False, (
                f"${VISIBILITY_ENV}={os.environ[VISIBILITY_ENV]} is set: ai2thor 2.1.0 would send it as the "
                "visibility distance of every action instead of ALFRED's 1.5 m; unset it"
            )
        if local_executable_path is not None:
            if not Path(local_executable_path).is_file():
                return False, f"local_executable_path {local_executable_path} is not a file"
            if not os.access(local_executable_path, os.X_OK):
                return False, f"local_executable_path {local_executable_path} is not executable (chmod +x)"
            return True, f"ai2thor {AI2THOR_VERSION} with the local Unity build {local_executable_path}"
        display = x_display or os.environ.get("DISPLAY")
        if not display:
            return False, (
                "no X display: $DISPLAY is unset and neither x_display nor local_executable_path was given "
                "(start an X server, e.g. `Xvfb :0 -screen 0 1024x768x24 &`, then pass x_display='0')"
            )
        return True, (
            f"ai2thor {AI2THOR_VERSION} on X display {display} "
            f"(the Unity build {BUILD} downloads to ~/.ai2thor at first start)"
        )

    @staticmethod
    def settings(timeout: float = DEFAULT_TIMEOUT) -> dict[str, Any]:
        """What a run of this backend depends on besides its input (recorded in the manifest)."""
        return {
            "ai2thor": AI2THOR_VERSION,
            "build": BUILD,
            "visibility_distance": INITIALIZE["visibility_distance"],
            "timeout_s": float(timeout),
        }

    def __init__(
        self,
        x_display: str | None = None,
        local_executable_path: str | os.PathLike | None = None,
        dump_dir: str | os.PathLike | None = None,
        controller: Any = None,
        controller_factory: Callable[[], Any] | None = None,
        timeout: float = DEFAULT_TIMEOUT,
        **_: Any,
    ):
        if VISIBILITY_ENV in os.environ:
            raise BackendUnavailable(f"thor backend: {self.available()[1]}")
        self.dump_dir = Path(dump_dir) if dump_dir is not None else None
        self.timeout = float(timeout)
        self._injected = controller
        self._factory = controller_factory
        self._where = (x_display, None if local_executable_path is None else str(local_executable_path))
        self.restarts = 0
        self.player: Player | None = self._new_player()

    def _new_player(self) -> Player:
        if self._injected is not None:
            return Player(self._injected, self.timeout, owned=False)
        if self._factory is not None:
            return Player(self._factory(), self.timeout)
        x_display, exe = self._where
        ok, why = self.available(x_display=x_display, local_executable_path=exe)
        if not ok:
            raise BackendUnavailable(f"thor backend: {why}")
        try:
            return Player.start(x_display, exe, QUALITY, SCREEN, self.timeout)
        except Exception as e:  # download failure, bad display (an assert in 2.1.0), missing build...
            raise BackendUnavailable(f"thor backend: AI2-THOR {AI2THOR_VERSION} did not start: {e!r}") from e

    def _step(self, call: dict[str, Any], what: str) -> dict[str, Any]:
        try:
            return self.player.step(call)
        except ValueError as e:  # 2.1.0 raises ValueError for an InvalidAction
            raise ReplayError(f"{what}: AI2-THOR rejected {call['action']}: {e}") from None
        except PlayerFailure as e:
            raise PlayerFailure(f"{what}: {e}") from None

    def _clean_sink(self, meta: dict[str, Any], faucet: str, what: str) -> tuple[dict[str, Any], str | None]:
        """ALFRED's ``ThorEnv.check_clean``: one ``Pass``, then ``CleanObject`` on each dirty object in the
        visible sink basin closest to the faucet."""
        meta = self._step({"action": "Pass"}, what)
        if _failed(meta):
            return meta, f"{what}: Pass after {faucet} failed in AI2-THOR: {meta.get('errorMessage', '')}"
        objs = {o["objectId"]: o for o in meta["objects"]}
        ref = objs.get(faucet)
        basins = [o for o in meta["objects"] if o["objectType"] == "SinkBasin" and o.get("visible")]
        if ref is None or not basins:
            return meta, f"{what}: no visible SinkBasin near {faucet} to clean (ALFRED's check_clean)"
        p = np.array([ref["position"][k] for k in "xyz"])
        basin = min(
            basins, key=lambda o: float(np.linalg.norm(np.array([o["position"][k] for k in "xyz"]) - p))
        )
        for oid in basin.get("receptacleObjectIds") or []:
            o = objs.get(oid)
            if o is None or not (o.get("dirtyable") and o.get("isDirty")):
                continue
            meta = self._step({"action": "CleanObject", "objectId": oid}, what)
            if _failed(meta):
                return meta, f"{what}: CleanObject {oid} failed in AI2-THOR: {meta.get('errorMessage', '')}"
            objs = {o["objectId"]: o for o in meta["objects"]}
        return meta, None

    def _run(self, episode: Episode) -> tuple[list[dict], str | None]:
        """Restore and step through one episode: the dump states, and why it stopped early (or None)."""
        if episode.scene != f"FloorPlan{episode.scene_num}":
            msg = f"disagrees with scene.scene_num {episode.scene_num}"
            raise ReplayError(f"scene.floor_plan: {episode.scene} {msg}")
        lows = episode.low_actions
        try:
            self.player.reset(f"FloorPlan{episode.scene_num}")  # ai2thor 2.1.0 appends "_physics"
        except PlayerFailure as e:
            raise PlayerFailure(f"scene: {e}") from None
        meta: dict[str, Any] = {}
        for where, call in restore_calls(episode):
            meta = self._step(call, where)
            if _failed(meta):
                name = " ".join(str(call[k]) for k in ("action", "StateChange") if k in call)
                return [], f"{where}: {name} failed in AI2-THOR: {meta.get('errorMessage', '')}"
        ends = _goto_ends(episode)
        state, objects = compact_state(meta, lows[0].action, None)
        states = [state]
        for k, low in enumerate(lows):
            what = f"plan.low_actions[{k}]"
            if low.action in INTERACT_ACTIONS:
                target = low.receptacle_object_id if low.action == "PutObject" else low.object_id
                if target not in _visible(meta):
                    where = _fmt(_pose(meta))
                    return states, f"{what}: {low.action} target {target} not visible in AI2-THOR ({where})"
            meta = self._step(action_call(low, meta), what)
            if _failed(meta):
                target = f" {low.object_id}" if low.object_id else ""
                why = meta.get("errorMessage", "")
                return states, f"{what}: {low.action}{target} failed in AI2-THOR: {why}"
            error = None
            if low.action == "ToggleObjectOn" and "Faucet" in (low.object_id or ""):
                meta, error = self._clean_sink(meta, low.object_id, what)
            state, objects = compact_state(meta, lows[k + 1].action if k + 1 < len(lows) else "End", objects)
            states.append(state)
            if error is not None:
                return states, error
            step = ends.get(k)
            if step is not None:
                loc = step.planner["location"]
                got, want = _pose(meta), _planner_pose(loc)
                if _off(got, want):
                    return states, (
                        f"plan.high_pddl[{step.high_idx}]: GotoLocation diverged after {what}: "
                        f"AI2-THOR at {_fmt(got)}, the planner's {loc} is {_fmt(want)}"
                    )
        return states, None

    def _attempt(self, episode: Episode) -> tuple[list[dict], str | None]:
        """One episode, retried once on a fresh player when the player crashes or hangs."""
        first = None
        for _ in range(2):
            try:
                return self._run(episode)
            except PlayerFailure as e:
                self.player.kill()
                self.player = None
                self.restarts += 1
                self.player = self._new_player()  # BackendUnavailable here ends the run: nothing can replay
                if self._injected is not None or first is not None:
                    again = "" if first is None else f"; first try: {first}"
                    return [], f"simulator: {e}{again}"
                first = str(e)
        raise AssertionError("unreachable")

    def replay(self, episode: Episode, layout: SceneLayout | None = None) -> EpisodeReplay:
        try:
            states, error = self._attempt(episode)
        except ReplayError as e:  # rejected outright; still dumped, so the cache quarantines it alike
            states, error = [], str(e)
        except BackendUnavailable:
            raise
        except Exception as e:  # anything else is this episode's reason too, dumped like the rest
            states, error = [], f"{type(e).__name__}: {e}"
        dump = make_dump(episode, states, ai2thor_version=AI2THOR_VERSION, build=BUILD, error=error)
        if self.dump_dir is not None:
            write_dump(self.dump_dir, dump)
        if error is not None:
            raise ReplayError(error)
        return replay_from_dump(dump, episode, self.name)

    def close(self) -> None:
        """Stop the simulator this backend started (an injected controller is the caller's)."""
        if self.player is not None:
            self.player.close()
        self.player = None

    def __enter__(self) -> ThorBackend:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
