"""The thor backend against a fake AI2-THOR 2.1.0 controller: exact calls, rows, dumps, failures."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import importlib.util

import numpy as np
import pytest

from replay import thor
from replay.base import BackendUnavailable, ReplayError
from replay.cache import CacheBackend, dump_path, read_dump
from replay.thor import ThorBackend
from tests.replay import thor_fakes
from tests.replay.thor_fakes import (
    APPLE,
    APPLE_SLICE,
    FRIDGE,
    KNIFE,
    LAMP,
    TABLE,
    VISIBLE,
    FakeController,
    episode_dict,
    make_episode,
)

# ALFRED's sequence, written from its source (askforalfred/alfred, 2.1.0-era env/thor_env.py at
# 6515966f and gen/scripts/augment_trajectories.py at 062f8e7b; docs/replay-backends.md cites the lines).
# thor_env.py:13-17 DEFAULT_RENDER_SETTINGS, used by look_angle (thor_env.py:336-363).
LOOK = {
    "tempRenderChange": True,
    "renderNormalsImage": False,
    "renderImage": True,
    "renderClassImage": False,
    "renderObjectImage": False,
    "renderDepthImage": False,
}
Y = 0.9009992
# gen/constants.py: AGENT_STEP_SIZE / RECORD_SMOOTHING_FACTOR = 0.25 / 1, CAMERA_HEIGHT_OFFSET 0.75,
# RENDER_* all True, VISIBILITY_DISTANCE 1.5.
INIT = {"action": "Initialize", "gridSize": 0.25, "cameraY": 0.75, "renderImage": True,
        "renderDepthImage": True, "renderClassImage": True, "renderObjectImage": True,
        "visibility_distance": 1.5, "makeAgentsVisible": False}


def alfred_restore(traj: dict) -> list[tuple]:
    """augment_traj: env.reset(scene_name) (ThorEnv.reset: reset + Initialize), env.restore_scene(...)
    (Initialize, SetObjectToggles if any, the two SetStateOfAllObjects if dirty_and_empty,
    SetObjectPoses), then env.step(dict(init_action)), every argument as the trajectory has it."""
    sc = traj["scene"]
    calls = [("reset", f"FloorPlan{sc['scene_num']}"), ("step", INIT), ("step", INIT)]
    if len(sc["object_toggles"]) > 0:
        calls.append(("step", {"action": "SetObjectToggles", "objectToggles": sc["object_toggles"]}))
    if sc["dirty_and_empty"]:
        calls.append(("step", {"action": "SetStateOfAllObjects", "StateChange": "CanBeDirty",
                               "forceAction": True}))
        calls.append(("step", {"action": "SetStateOfAllObjects", "StateChange": "CanBeFilled",
                               "forceAction": False}))
    calls.append(("step", {"action": "SetObjectPoses", "objectPoses": sc["object_poses"]}))
    calls.append(("step", dict(sc["init_action"])))
    return calls


def expected_calls() -> list[tuple]:
    """ALFRED's calls for the fixture episode: the restore, then per low action the api_action cut to
    ALFRED's keys (augment_trajectories.py:137) and sent by ThorEnv.step (thor_env.py:129-152):
    LookUp/LookDown as look_angle's 15-degree TeleportFull from the current pose, the rest as they are."""
    return alfred_restore(episode_dict()) + [
        ("step", {"action": "TeleportFull", "rotation": 270.0, "x": -1.0, "z": 1.0, "y": Y, "horizon": 45.0,
                  **LOOK}),
        ("step", {"action": "MoveAhead", "forceAction": True}),  # moveMagnitude is not one of the kept keys
        ("step", {"action": "RotateRight", "forceAction": True}),
        ("step", {"action": "PickupObject", "objectId": KNIFE, "forceAction": True}),
        ("step", {"action": "SliceObject", "objectId": APPLE, "forceAction": True}),
        ("step", {"action": "OpenObject", "objectId": FRIDGE, "forceAction": True}),
        ("step", {"action": "PutObject", "objectId": KNIFE, "receptacleObjectId": FRIDGE,
                  "placeStationary": True, "forceAction": True}),
        ("step", {"action": "TeleportFull", "rotation": 0.0, "x": -1.25, "z": 1.0, "y": Y, "horizon": 30.0,
                  **LOOK}),
    ]


def _all_plain(v) -> bool:
    if isinstance(v, dict):
        return all(isinstance(k, str) and _all_plain(x) for k, x in v.items())
    if isinstance(v, list):
        return all(_all_plain(x) for x in v)
    return type(v) in (str, bool, int, float, type(None))


def test_exact_call_sequence():
    fake = FakeController(VISIBLE)
    ThorBackend(controller=fake).replay(make_episode(), None)
    assert fake.calls == expected_calls()


def test_every_step_sends_plain_python_values():
    fake = FakeController(VISIBLE)
    ThorBackend(controller=fake).replay(make_episode(), None)
    for call in fake.calls:
        if call[0] == "step":
            assert _all_plain(call[1]), call
    # numpy floats in an episode would still go out as Python floats
    low = make_episode().low_actions[0]
    meta = {"agent": {"position": {"x": np.float64(1.0), "y": np.float32(0.5), "z": np.float64(2.0)},
                      "rotation": {"y": np.float64(90.00004)}, "cameraHorizon": np.float64(30.0)}}
    call = thor.action_call(low, meta)
    assert _all_plain(call) and call["rotation"] == 90.0 and call["horizon"] == 45.0


def test_no_toggles_no_dirty_skips_those_steps():
    fake = FakeController(VISIBLE)
    ep = make_episode(object_toggles=[], dirty_and_empty=False)
    ThorBackend(controller=fake).replay(ep, None)
    sent = [c[1]["action"] for c in fake.calls if c[0] == "step"][:4]
    assert sent == ["Initialize", "Initialize", "SetObjectPoses", "TeleportFull"]


def test_rows_come_from_the_metadata():
    ep = make_episode()
    r = ThorBackend(controller=FakeController(VISIBLE)).replay(ep, None)
    assert (r.episode_id, r.split, r.scene, r.backend) == (ep.episode_id, "valid_seen", "FloorPlan7", "thor")
    # every type in the start state's metadata, visible or not; the slice appears only later
    assert r.object_types == ("Apple", "DeskLamp", "DiningTable", "Fridge", "Knife")
    assert len(r.states) == len(ep.low_actions) + 1
    assert [s.state_idx for s in r.states] == list(range(9))
    assert [s.action for s in r.states] == [a.action for a in ep.low_actions] + ["End"]
    assert [s.high_idx for s in r.states] == [0, 0, 0, 1, 2, 3, 3, 3, 3]
    poses = [(s.x, s.y, s.z, s.rotation, s.horizon) for s in r.states]
    assert poses[0] == (-1.0, Y, 1.0, 270.0, 30.0)
    assert poses[1] == (-1.0, Y, 1.0, 270.0, 45.0)
    assert poses[2] == (-1.25, Y, 1.0, 270.0, 45.0)
    assert poses[3:8] == [(-1.25, Y, 1.0, 0.0, 45.0)] * 5
    assert poses[8] == (-1.25, Y, 1.0, 0.0, 30.0)
    for s, vis in zip(r.states, VISIBLE, strict=True):
        assert s.visible_object_ids == tuple(sorted(vis))
    assert r.states[0].visible_types == ("Apple", "DiningTable")
    assert r.states[5].visible_object_ids == (APPLE_SLICE, TABLE, FRIDGE)
    assert r.states[5].visible_types == ("AppleSliced", "DiningTable", "Fridge")
    assert r.states[8].visible_types == ()


def test_failed_action_is_a_replay_error_naming_the_step(tmp_path):
    fake = FakeController(VISIBLE, fail_at=4)  # the PickupObject (low action 3)
    with pytest.raises(ReplayError, match=r"plan\.low_actions\[3\]: PickupObject Knife\|.* failed .*blocked"):
        ThorBackend(controller=fake, dump_dir=tmp_path).replay(make_episode(), None)
    # it stops there, as ALFRED's replay does
    assert fake.calls[-1][1]["action"] == "PickupObject"


def test_invalid_action_is_a_replay_error(tmp_path):
    fake = FakeController(VISIBLE, reject_at=2)
    msg = r"plan\.low_actions\[1\]: AI2-THOR rejected MoveAhead: InvalidAction"
    with pytest.raises(ReplayError, match=msg):
        ThorBackend(controller=fake, dump_dir=tmp_path).replay(make_episode(), None)


def test_failures_are_dumped_and_the_cache_quarantines_them_alike(tmp_path):
    ep = make_episode()
    for kw in ({"fail_at": 4}, {"reject_at": 2}):
        with pytest.raises(ReplayError) as from_thor:
            ThorBackend(controller=FakeController(VISIBLE, **kw), dump_dir=tmp_path).replay(ep, None)
        with pytest.raises(ReplayError) as from_cache:
            CacheBackend(tmp_path).replay(ep, None)
        assert str(from_cache.value) == str(from_thor.value)


def test_failed_init_action_is_a_replay_error():
    msg = "scene.init_action: TeleportFull failed in AI2-THOR: TeleportFull blocked"
    with pytest.raises(ReplayError, match=msg):
        ThorBackend(controller=FakeController(VISIBLE, fail_at=0)).replay(make_episode(), None)


def test_scene_name_and_number_must_agree():
    ep = make_episode(floor_plan="FloorPlan8")
    with pytest.raises(ReplayError, match="scene.floor_plan: FloorPlan8 disagrees with scene.scene_num 7"):
        ThorBackend(controller=FakeController(VISIBLE)).replay(ep, None)


def test_dump_round_trip_through_the_cache(tmp_path):
    ep = make_episode()
    from_thor = ThorBackend(controller=FakeController(VISIBLE), dump_dir=tmp_path).replay(ep, None)
    path = tmp_path / "valid_seen" / f"{ep.episode_id}.json.zst"
    assert dump_path(tmp_path, ep.split, ep.episode_id) == path and path.is_file()
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temp file left behind
    from_cache = CacheBackend(tmp_path).replay(ep, None)
    assert from_cache.backend == "cache"
    assert dataclasses.replace(from_cache, backend="thor") == from_thor


def test_dump_holds_the_raw_object_states(tmp_path):
    ep = make_episode()
    ThorBackend(controller=FakeController(VISIBLE), dump_dir=tmp_path).replay(ep, None)
    first = (tmp_path / "valid_seen" / f"{ep.episode_id}.json.zst").read_bytes()
    d = read_dump(dump_path(tmp_path, ep.split, ep.episode_id))
    assert (d["ai2thor_version"], d["build"], d["error"]) == ("2.1.0", "thor-201909061227-Linux64", None)
    st = d["states"]
    assert sorted(o["objectId"] for o in st[0]["objects"]) == sorted([APPLE, KNIFE, FRIDGE, TABLE, LAMP])
    assert next(o for o in st[0]["objects"] if o["objectId"] == LAMP)["isToggled"] is True
    assert st[1]["objects"] == [] and st[1]["removed"] == []  # only changes are stored
    knife = [o for o in st[4]["objects"] if o["objectId"] == KNIFE]
    assert knife and knife[0]["isPickedUp"] is True and knife[0]["parentReceptacles"] is None
    assert st[5]["removed"] == [APPLE] and [o["objectId"] for o in st[5]["objects"]] == [APPLE_SLICE]
    assert [o["parentReceptacles"] for o in st[7]["objects"] if o["objectId"] == KNIFE] == [[FRIDGE]]
    # rebuilding gives the same bytes
    ThorBackend(controller=FakeController(VISIBLE), dump_dir=tmp_path).replay(ep, None)
    assert (tmp_path / "valid_seen" / f"{ep.episode_id}.json.zst").read_bytes() == first


def test_close_stops_only_an_owned_controller():
    fake = FakeController(VISIBLE)
    b = ThorBackend(controller=fake)
    b.close()
    assert ("stop",) not in fake.calls


# -- availability -------------------------------------------------------------------


def test_available_without_display(monkeypatch):
    monkeypatch.setattr(thor, "package_problem", lambda *a: None)
    monkeypatch.delenv("DISPLAY", raising=False)
    ok, why = ThorBackend.available()
    assert not ok
    assert "no X display" in why and "$DISPLAY" in why and "local_executable_path" in why
    with pytest.raises(BackendUnavailable, match="no X display"):
        ThorBackend()


def test_available_with_display_or_local_build(monkeypatch, tmp_path):
    monkeypatch.setattr(thor, "package_problem", lambda *a: None)
    monkeypatch.delenv("DISPLAY", raising=False)
    assert ThorBackend.available(x_display="0")[0]
    monkeypatch.setenv("DISPLAY", ":1")
    ok, why = ThorBackend.available()
    assert ok and ":1" in why
    monkeypatch.delenv("DISPLAY")
    exe = tmp_path / "thor-201909061227-Linux64"
    ok, why = ThorBackend.available(local_executable_path=exe)
    assert not ok and str(exe) in why and "not a file" in why
    exe.write_bytes(b"")
    ok, why = ThorBackend.available(local_executable_path=exe)
    assert not ok and "not executable" in why
    exe.chmod(0o755)
    assert ThorBackend.available(local_executable_path=exe)[0]


def test_available_checks_the_packages(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    if importlib.util.find_spec("ai2thor") is None:
        ok, why = ThorBackend.available()
        assert not ok and "ai2thor is not installed" in why and "qagen[thor]" in why
        with pytest.raises(BackendUnavailable, match="ai2thor is not installed"):
            ThorBackend(x_display="0")
    versions = {"ai2thor": "2.1.0", "flask": "2.0.3", "Werkzeug": "3.0.1"}
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: object())
    monkeypatch.setattr(importlib.metadata, "version", lambda name: versions[name])
    ok, why = ThorBackend.available()
    assert not ok and "Werkzeug 3.0.1" in why and "Werkzeug==2.0.3" in why
    versions.update(ai2thor="5.0.0", Werkzeug="2.0.3")
    ok, why = ThorBackend.available()
    assert not ok and "ai2thor 5.0.0" in why and "ai2thor==2.1.0" in why
    versions["ai2thor"] = "2.1.0"
    assert ThorBackend.available()[0]


# -- each way a real run goes wrong ------------------------------------------------------------


@pytest.mark.parametrize(
    ("action", "field"),
    [
        ("Initialize", "scene: Initialize"),
        ("SetObjectToggles", "scene.object_toggles: SetObjectToggles"),
        ("SetStateOfAllObjects", "scene.dirty_and_empty: SetStateOfAllObjects CanBeDirty"),
        ("SetObjectPoses", "scene.object_poses: SetObjectPoses"),
    ],
)
def test_every_failed_restore_call_quarantines_with_its_name(tmp_path, action, field):
    fake = FakeController(VISIBLE, faults=[{"action": action, "kind": "fail"}])
    ep = make_episode()
    with pytest.raises(ReplayError, match=f"^{field} failed in AI2-THOR: {action} failed") as e:
        ThorBackend(controller=fake, dump_dir=tmp_path).replay(ep, None)
    assert fake.calls[-1][1]["action"] == action  # nothing is stepped on a wrong scene
    with pytest.raises(ReplayError) as cached:
        CacheBackend(tmp_path).replay(ep, None)
    assert str(cached.value) == str(e.value)


def test_only_the_second_dirty_state_change_failing_is_caught():
    fake = FakeController(VISIBLE)
    step = fake.step

    def second_fails(action):
        ev = step(action)
        if action.get("StateChange") == "CanBeFilled":
            ev.metadata.update(lastActionSuccess=False, errorMessage="no fillable objects")
        return ev

    fake.step = second_fails
    msg = r"^scene\.dirty_and_empty: SetStateOfAllObjects CanBeFilled failed"
    with pytest.raises(ReplayError, match=msg):
        ThorBackend(controller=fake).replay(make_episode(), None)


def test_goto_ending_off_the_planner_pose_quarantines_with_both_poses(tmp_path):
    # MoveAhead "succeeds" without moving, as when a moved object blocks it.
    fake = FakeController(VISIBLE, faults=[{"action": "MoveAhead", "kind": "still"}])
    msg = (
        r"^plan\.high_pddl\[0\]: GotoLocation diverged after plan\.low_actions\[2\]: "
        r"AI2-THOR at x=-1\.00 z=1\.00 rotation=0 horizon=45, "
        r"the planner's loc\|-5\|4\|0\|45 is x=-1\.25 z=1\.00 rotation=0 horizon=45$"
    )
    with pytest.raises(ReplayError, match=msg):
        ThorBackend(controller=fake, dump_dir=tmp_path).replay(make_episode(), None)
    assert fake.calls[-1][1]["action"] == "RotateRight"  # stops at the divergence
    assert len(read_dump(dump_path(tmp_path, "valid_seen", make_episode().episode_id))["states"]) == 4


def test_goto_pose_tolerates_float_noise():
    ep = make_episode()
    fake = FakeController(VISIBLE)
    step = fake.step

    def noisy(action):
        ev = step(action)
        ev.metadata["agent"]["position"]["x"] += 0.004
        ev.metadata["agent"]["rotation"]["y"] += 359.99 if action["action"] == "RotateRight" else 0.0
        return ev

    fake.step = noisy
    assert len(ThorBackend(controller=fake).replay(ep, None).states) == 9


def test_interaction_target_not_visible_quarantines():
    vis = [list(v) for v in VISIBLE]
    vis[3] = [FRIDGE]  # the knife is out of view when it is picked up
    msg = r"^plan\.low_actions\[3\]: PickupObject target Knife\|.* not visible"
    with pytest.raises(ReplayError, match=msg):
        ThorBackend(controller=FakeController(vis)).replay(make_episode(), None)


FAUCET = "Faucet|-00.50|+01.00|-01.00"
SINK = "Sink|-00.50|+00.90|-00.80|SinkBasin"
FAR_SINK = "Sink|+03.00|+00.90|+03.00|SinkBasin"
MUG = "Mug|-00.50|+00.90|-00.80"
CUP = "Cup|-00.50|+00.90|-00.70"


def _sink_objects():
    base = {"visible": False, "isDirty": False, "dirtyable": False, "parentReceptacles": None,
            "receptacleObjectIds": [], "isToggled": False, "position": {"x": -0.5, "y": 0.9, "z": -0.8}}
    return [
        dict(base, objectId=FAUCET, objectType="Faucet", position={"x": -0.5, "y": 1.0, "z": -1.0}),
        dict(base, objectId=SINK, objectType="SinkBasin", receptacleObjectIds=[CUP, MUG]),
        dict(base, objectId=FAR_SINK, objectType="SinkBasin", receptacleObjectIds=[MUG],
             position={"x": 3.0, "y": 0.9, "z": 3.0}),
        dict(base, objectId=MUG, objectType="Mug", dirtyable=True, isDirty=True, parentReceptacles=[SINK]),
        dict(base, objectId=CUP, objectType="Cup", dirtyable=True, isDirty=False, parentReceptacles=[SINK]),
    ]


def _faucet_episode():
    from tests.replay.thor_fakes import _low

    d = episode_dict()
    d["plan"]["low_actions"] = [_low("ToggleObjectOn", 0, objectId=FAUCET, forceAction=True),
                                _low("ToggleObjectOff", 0, objectId=FAUCET, forceAction=True)]
    d["plan"]["high_pddl"] = [{"high_idx": 0, "discrete_action": {"action": "CleanObject", "args": ["mug"]},
                               "planner_action": {"action": "CleanObject", "objectId": MUG}}]
    from qagen.sources.episode import parse_episode

    return parse_episode(d, "valid_seen", f"pick_clean_then_place_in_recep-Mug/{d['task_id']}", "test.json")


def test_faucet_on_cleans_the_dirty_objects_of_the_nearest_visible_basin(tmp_path):
    ep = _faucet_episode()
    fake = FakeController(None, extra=_sink_objects())
    r = ThorBackend(controller=fake, dump_dir=tmp_path).replay(ep, None)
    sent = [c[1] for c in fake.calls if c[0] == "step"][len(alfred_restore(episode_dict())) - 1:]
    # ThorEnv.check_clean (thor_env.py:463-478): Pass, then CleanObject on each dirty object in the basin
    assert sent == [
        {"action": "ToggleObjectOn", "objectId": FAUCET, "forceAction": True},
        {"action": "Pass"},
        {"action": "CleanObject", "objectId": MUG},
        {"action": "ToggleObjectOff", "objectId": FAUCET, "forceAction": True},
    ]
    st = read_dump(dump_path(tmp_path, "valid_seen", ep.episode_id))["states"]
    assert [o["isDirty"] for o in st[0]["objects"] if o["objectId"] == MUG] == [True]
    assert [o["isDirty"] for o in st[1]["objects"] if o["objectId"] == MUG] == [False]  # after the toggle
    assert len(r.states) == 3


def test_faucet_without_a_visible_basin_quarantines():
    objs = [dict(o, visible=False) for o in _sink_objects()]
    fake = FakeController([[FAUCET], [FAUCET]], extra=objs)
    with pytest.raises(ReplayError, match=r"^plan\.low_actions\[0\]: no visible SinkBasin near Faucet"):
        ThorBackend(controller=fake).replay(_faucet_episode(), None)


def test_visibility_distance_from_the_environment_is_refused(monkeypatch):
    monkeypatch.setenv("AI2THOR_VISIBILITY_DISTANCE", "5")
    monkeypatch.setattr(thor, "package_problem", lambda *a: None)
    ok, why = ThorBackend.available(x_display="0")
    assert not ok and "AI2THOR_VISIBILITY_DISTANCE=5" in why and "1.5 m" in why
    with pytest.raises(BackendUnavailable, match="AI2THOR_VISIBILITY_DISTANCE"):
        ThorBackend(controller=FakeController(VISIBLE))


def test_other_exceptions_are_dumped_with_their_reason(tmp_path):
    fake = FakeController(VISIBLE)
    fake.step = lambda action: (_ for _ in ()).throw(KeyError("agent"))
    ep = make_episode()
    with pytest.raises(ReplayError, match="^KeyError: 'agent'$"):
        ThorBackend(controller=fake, dump_dir=tmp_path).replay(ep, None)
    with pytest.raises(ReplayError, match="^KeyError: 'agent'$"):  # not "not in the cache"
        CacheBackend(tmp_path).replay(ep, None)


# A hung fake blocks until released; a healthy one answers in microseconds. The deadline is far
# above the latter, so a loaded machine never turns a healthy call into a "hang", and the
# tests still take only a few seconds a hang.
HANG_TIMEOUT = 2.0


def _factory(made, **kw):
    fired = thor_fakes.Fired()

    def make():
        made.append(FakeController(VISIBLE, fired=fired, **kw))
        return made[-1]

    return make


def test_a_hung_player_is_killed_restarted_and_the_episode_retried_once():
    made: list = []
    faults = [{"action": "RotateRight", "kind": "hang", "times": 1}]
    b = ThorBackend(controller_factory=_factory(made, faults=faults), timeout=HANG_TIMEOUT)
    r = b.replay(make_episode(), None)
    assert len(made) == 2 and b.restarts == 1 and len(r.states) == 9
    assert made[1].calls == expected_calls()  # the retry replays the whole episode on the new player
    assert ("stop",) not in made[0].calls  # the hung one was killed, not asked to stop
    made[0].release.set()
    b.close()
    assert made[1].calls[-1] == ("stop",)


def test_a_player_that_hangs_again_quarantines_the_episode_and_the_next_one_runs(tmp_path):
    made: list = []
    faults = [{"action": "RotateRight", "kind": "hang", "times": 2}]
    b = ThorBackend(controller_factory=_factory(made, faults=faults), timeout=HANG_TIMEOUT, dump_dir=tmp_path)
    ep = make_episode()
    msg = (rf"^simulator: plan\.low_actions\[2\]: RotateRight: no answer from the Unity player within "
           rf"{HANG_TIMEOUT:g} s; killed it; first try: plan\.low_actions\[2\]: RotateRight: no answer")
    with pytest.raises(ReplayError, match=msg):
        b.replay(ep, None)
    with pytest.raises(ReplayError, match="^simulator: "):
        CacheBackend(tmp_path).replay(ep, None)
    assert len(b.replay(ep, None).states) == 9  # a third player, healthy
    assert len(made) == 3
    for m in made:
        m.release.set()
    b.close()


def test_an_injected_controller_is_never_restarted():
    fake = FakeController(VISIBLE, faults=[{"action": "MoveAhead", "kind": "hang"}])
    b = ThorBackend(controller=fake, timeout=HANG_TIMEOUT)
    with pytest.raises(ReplayError, match=r"^simulator: plan\.low_actions\[1\]: MoveAhead: no answer"):
        b.replay(make_episode(), None)
    fake.release.set()
    b.close()
    assert ("stop",) not in fake.calls


def test_player_starts_are_serialised_across_processes(tmp_path, monkeypatch):
    """While one start holds the lock, another open of the file (as another process makes) cannot
    take it, and a second start waits for the first to leave: events order the threads, no sleep."""
    import fcntl
    import threading

    from replay import thor_player

    monkeypatch.setenv("HOME", str(tmp_path))
    lock = tmp_path / ".ai2thor" / "qagen-start.lock"
    order: list[str] = []
    a_in, a_may_leave = threading.Event(), threading.Event()

    def start(name):
        with thor_player._start_lock():  # each holder opens the file itself, as another process would
            order.append(f"{name} in")
            if name == "a":
                a_in.set()
                assert a_may_leave.wait(60)
            order.append(f"{name} out")

    def can_take() -> bool:
        with open(lock, "a") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return False
            fcntl.flock(fh, fcntl.LOCK_UN)
            return True

    a, b = (threading.Thread(target=start, args=(n,), daemon=True) for n in "ab")
    a.start()
    try:
        assert a_in.wait(60)
        assert not can_take()  # held: exclusive against any other open of the file
        b.start()  # blocks in flock until a leaves
    finally:
        a_may_leave.set()  # a failed assert above must not leave a waiting
    a.join(60)
    b.join(60)
    assert order == ["a in", "a out", "b in", "b out"]
    assert can_take()  # both released it
