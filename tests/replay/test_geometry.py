"""The geometry backend's state-tracking rules, on hand-made episodes."""

from __future__ import annotations

import numpy as np
import pytest

from replay import camera
from replay.base import ReplayError
from replay.geometry import follow_poses, receptacle_views, replay_episode
from replay.objects import id_position, thor_object_id

from .handmade import APPLE, COUNTER, FRIDGE, KNIFE, LAYOUT, MUG, episode, fetch_apple, low


def _vis(rep, k):
    return set(rep.states[k].visible_object_ids)


@pytest.mark.parametrize(
    ("xyz", "want"),
    [
        ((-1.06499982, 0.12026535, 3.64031482), "SoapBar|-01.07|+00.12|+03.64"),  # 7 digits, half away from 0
        ((-3.689219, 0.0406776667, 0.595), "SoapBar|-03.69|+00.04|+00.60"),
        ((-0.0037561655, 0.789788663, 6.541539), "SoapBar|00.00|+00.79|+06.54"),  # negative zero: no sign
        ((2.17615461, 0.0, -0.5715845), "SoapBar|+02.18|+00.00|-00.57"),
        ((-1.29699993, 1.765, 0.0403), "SoapBar|-01.30|+01.77|+00.04"),
    ],
)
def test_object_ids_use_ai2thor_formatting(xyz, want):
    assert thor_object_id("SoapBar", *xyz) == want
    assert id_position(want) == pytest.approx(xyz, abs=0.0051)


def test_poses_follow_the_discrete_actions():
    ep = episode(
        [
            low("MoveAhead", 0),
            low("RotateRight", 0),
            low("MoveAhead", 0),
            low("MoveAhead", 0),
            low("LookDown", 0),
            low("RotateLeft", 0),
            low("RotateLeft", 0),
            low("LookUp", 0),
            low("LookUp", 0),
            low("MoveAhead", 0),
        ]
    )
    p = follow_poses(ep)
    assert p.shape == (11, 5)
    assert p[0].tolist() == [0.0, 0.9, 0.0, 0.0, 30.0]
    assert p[1, [0, 2]].tolist() == [0.0, 0.25]  # rotation 0 moves along +z
    assert p[4, [0, 2, 3]].tolist() == [0.5, 0.25, 90.0]  # rotation 90 moves along +x
    assert p[5, 4] == 45.0  # LookDown: +15
    assert p[7, 3] == 270.0
    assert p[9, 4] == 15.0
    assert p[10, [0, 2]].tolist() == [0.25, 0.25]  # rotation 270 moves along -x


def test_look_beyond_the_camera_limits_cannot_be_followed():
    ep = episode([low("LookDown", 0), low("LookDown", 0), low("LookDown", 0)])
    with pytest.raises(ReplayError, match="horizon 75"):
        follow_poses(ep)


def test_hidden_until_opened_and_hidden_again_when_closed():
    ep = episode(
        [
            low("LookDown", 0),
            low("OpenObject", 0, FRIDGE),
            low("LookUp", 0),
            low("CloseObject", 0, FRIDGE),
            low("LookUp", 0),
        ]
    )
    rep = replay_episode(ep, LAYOUT)
    assert FRIDGE in _vis(rep, 0)
    assert APPLE not in _vis(rep, 0) and APPLE not in _vis(rep, 1)  # inside the closed fridge
    assert APPLE in _vis(rep, 2) and APPLE in _vis(rep, 3)  # opened
    assert APPLE not in _vis(rep, 4) and "Apple" not in rep.states[5].visible_types


def test_held_object_follows_the_agent_and_lands_on_its_receptacle():
    rep = replay_episode(episode(fetch_apple()), LAYOUT)
    # held from state 2 (after the pickup) to state 4 (the put is executed from there)
    for k in (2, 3, 4):
        assert APPLE in _vis(rep, k), k
    assert FRIDGE not in _vis(rep, 4)  # turned right, the fridge is out of view...
    assert COUNTER in _vis(rep, 4)  # ... and the counter in it
    assert APPLE in _vis(rep, 5)  # put on the counter, in front of the agent
    assert APPLE not in _vis(rep, 7)  # facing -x now: the apple stays on the counter behind
    assert MUG in _vis(rep, 5) and KNIFE in _vis(rep, 5)


def test_put_object_position_is_on_the_receptacle():
    from replay.scene import SceneState

    ep = episode(fetch_apple())
    s = SceneState(ep, LAYOUT, follow_poses(ep))
    poses = follow_poses(ep)
    for la in ep.low_actions:
        if la.object_id is not None:
            s.apply(la.idx, la.action, la.object_id, la.receptacle_object_id, poses[la.idx])
    apple, counter = s.objs[APPLE], s.objs[COUNTER]
    assert s.held is None and apple.parent == COUNTER and apple.container is None
    assert np.all(np.abs(apple.pivot[[0, 2]] - counter.pivot[[0, 2]]) <= counter.half[[0, 2]] + 1e-9)
    assert apple.pivot[1] >= counter.centre[1]  # on top, not inside


def test_slicing_makes_the_slices_appear():
    ep = episode(
        [
            low("RotateRight", 0),
            low("PickupObject", 0, KNIFE),
            low("SliceObject", 0, MUG.replace("Mug", "Apple")),
            low("LookUp", 0),
        ],
        poses=[
            {"objectName": "Apple_1", "position": {"x": 1.0, "y": 0.9, "z": 0.2}, "rotation": {"y": 0}},
            {"objectName": "Knife_2", "position": {"x": 1.0, "y": 0.91, "z": -0.2}, "rotation": {"y": 0}},
        ],
    )
    apple = "Apple|+01.00|+00.90|+00.20"
    rep = replay_episode(ep, LAYOUT)
    assert "Apple" in rep.states[2].visible_types and "AppleSliced" not in rep.states[2].visible_types
    after = rep.states[3]
    assert "AppleSliced" in after.visible_types and "Apple" not in after.visible_types
    assert f"{apple}|AppleSliced_1" in after.visible_object_ids
    assert "Knife" in after.visible_types  # still held


def test_a_slice_can_be_picked_up_and_carried():
    lows = [
        low("RotateRight", 0),
        low("PickupObject", 0, KNIFE),
        low("SliceObject", 0, "Apple|+01.00|+00.90|+00.20"),
        low("PutObject", 0, KNIFE, COUNTER),
        low("PickupObject", 0, "Apple|+01.00|+00.90|+00.20|AppleSliced_2"),
        low("RotateLeft", 0),
        low("RotateLeft", 0),
    ]
    ep = episode(
        lows,
        poses=[
            {"objectName": "Apple_1", "position": {"x": 1.0, "y": 0.9, "z": 0.2}, "rotation": {"y": 0}},
            {"objectName": "Knife_2", "position": {"x": 1.0, "y": 0.91, "z": -0.2}, "rotation": {"y": 0}},
        ],
    )
    rep = replay_episode(ep, LAYOUT)
    last = rep.states[-1]
    assert last.visible_types == ("AppleSliced",)  # facing away: only the carried slice
    assert last.visible_object_ids == ("Apple|+01.00|+00.90|+00.20|AppleSliced_2",)


def test_type_without_a_position_is_never_visible_but_in_the_inventory():
    rep = replay_episode(episode([low("RotateLeft", 0), low("RotateLeft", 0), low("RotateLeft", 0)]), LAYOUT)
    assert "Window" in rep.object_types
    assert all("Window" not in s.visible_types for s in rep.states)
    assert rep.object_types == tuple(sorted(rep.object_types))


def test_contradicted_containment_is_released():
    # The plan picks the apple up without opening the fridge: it cannot have been inside.
    rep = replay_episode(episode([low("PickupObject", 0, APPLE), low("RotateRight", 0)]), LAYOUT)
    assert APPLE in _vis(rep, 0)


@pytest.mark.parametrize(
    ("lows", "match"),
    [
        ([low("PutObject", 0, APPLE, COUNTER)], "empty hands"),
        (
            [low("OpenObject", 0, FRIDGE), low("PickupObject", 0, APPLE), low("PickupObject", 0, MUG)],
            "while holding",
        ),
        ([low("PickupObject", 0, "Mug|+09.00|+00.90|+01.00")], "not in the scene"),
    ],
)
def test_actions_the_model_cannot_follow_raise(lows, match):
    with pytest.raises(ReplayError, match=match):
        replay_episode(episode(lows), LAYOUT)


def test_states_rows_and_target_pixel():
    rep = replay_episode(episode(fetch_apple()), LAYOUT)
    assert [s.state_idx for s in rep.states] == list(range(8))
    assert rep.states[-1].action == "End" and rep.states[-1].high_idx == 1
    assert rep.states[1].action == "PickupObject"
    u, v = rep.states[1].target_xy
    assert 0 <= u <= 300 and 0 <= v <= 300
    assert rep.states[0].target_xy is not None and rep.states[3].target_xy is None  # nav has none
    for s in rep.states:
        assert list(s.visible_object_ids) == sorted(set(s.visible_object_ids))


def test_camera_projects_the_view_centre_to_the_image_centre():
    pose = np.array([[0.0, 0.9, 0.0, 90.0, 30.0]])
    eye, axes = camera.frames(pose)
    point = eye[0] + 2.0 * axes[0, 2]
    assert camera.project(point[None, :], pose)[0, 0] == pytest.approx([150.0, 150.0])
    behind = eye[0] - axes[0, 2]
    assert np.isnan(camera.project(behind[None, :], pose)[0, 0]).all()


def test_visibility_distance_is_measured_from_the_eye_down():
    pose = np.array([[0.0, 0.9, 0.0, 0.0, 60.0]])
    half = np.full((1, 3), 0.05)
    # 1.4 m ahead on the floor: 2 m from the eye, but within the downward capsule's 1.5 m
    assert camera.boxes_visible(np.array([[0.0, 0.05, 1.4]]), half, pose)[0, 0]
    assert not camera.boxes_visible(
        np.array([[0.0, 0.05, 1.7]]), half, np.array([[0.0, 0.9, 0.0, 0.0, 30.0]])
    )[0, 0]


def test_receptacles_are_visible_from_their_layout_pose():
    views = dict(receptacle_views(LAYOUT, 0.9))
    assert views == {COUNTER: True, FRIDGE: True}


# -- oriented boxes, calibration, near objects, target boxes ----------------------------------
def test_a_quarter_turn_swaps_the_footprint_and_a_roll_stands_a_box_up():
    from replay.objects import box_of
    from replay.scene import _frame

    size, _ = box_of("Knife")
    assert size[0] > 5 * size[2]  # the calibrated knife lies along its local x
    hull0 = _frame("Knife", (0.0, 0.0, 0.0), True)[3]
    hull90 = _frame("Knife", (0.0, 90.0, 0.0), True)[3]
    assert hull0 == pytest.approx(size / 2)
    assert hull90 == pytest.approx(size[[2, 1, 0]] / 2)
    hull_roll = _frame("Knife", (0.0, 0.0, 90.0), True)[3]  # rolled about z: x turns to y
    assert hull_roll == pytest.approx(size[[1, 0, 2]] / 2)


def test_object_poses_rotation_turns_the_box_in_the_scene():
    turned = [
        {"objectName": "Knife_1", "position": {"x": 1.0, "y": 0.91, "z": -0.2}, "rotation": {"y": 90}},
        {"objectName": "Knife_2", "position": {"x": 1.0, "y": 0.91, "z": 0.3}, "rotation": {"y": 0}},
    ]
    ep = episode([low("RotateRight", 0)], poses=turned)
    s = SceneStateOf(ep)
    a, b = s.objs["Knife|+01.00|+00.91|-00.20"], s.objs["Knife|+01.00|+00.91|+00.30"]
    assert a.half[2] > 5 * a.half[0] and b.half[0] > 5 * b.half[2]


def SceneStateOf(ep):
    from replay.scene import SceneState

    return SceneState(ep, LAYOUT, follow_poses(ep))


def test_static_objects_face_the_agent_that_works_them():
    ep = episode([low("RotateRight", 0), low("PickupObject", 0, MUG), low("PutObject", 0, MUG, COUNTER)])
    s = SceneStateOf(ep)
    assert s.objs[COUNTER].euler == (0.0, 90.0, 0.0)  # the agent faced +x when it used the counter
    assert s.objs[FRIDGE].euler == (0.0, 0.0, 0.0)  # not used: the heading -openable.json stores


def test_near_objects_are_a_superset_of_the_visible_ones():
    far = [
        {"objectName": "Mug_1", "position": {"x": 0.0, "y": 0.9, "z": 0.5}, "rotation": {"y": 0}},
        # ahead, 1.65 m away horizontally: beyond the 1.5 m rule, within its 0.3 m margin
        {"objectName": "Mug_2", "position": {"x": 0.0, "y": 0.9, "z": 1.7}, "rotation": {"y": 0}},
        # ahead but 35 degrees to the side: outside the 30 degree half-angle, inside 40
        {"objectName": "Mug_3", "position": {"x": 0.85, "y": 0.9, "z": 1.0}, "rotation": {"y": 0}},
        {"objectName": "Mug_4", "position": {"x": 0.0, "y": 0.9, "z": -1.0}, "rotation": {"y": 0}},
    ]
    rep = replay_episode(episode([low("MoveAhead", 0)], poses=far), LAYOUT)
    s0 = rep.states[0]
    near, vis = set(s0.near_object_ids), set(s0.visible_object_ids)
    assert vis <= near
    assert "Mug|+00.00|+00.90|+00.50" in vis
    assert {"Mug|+00.00|+00.90|+01.70", "Mug|+00.85|+00.90|+01.00"} <= near - vis
    assert "Mug|+00.00|+00.90|-01.00" not in near  # behind the agent
    for s in rep.states:
        assert set(s.visible_object_ids) <= set(s.near_object_ids)
        assert list(s.near_object_ids) == sorted(s.near_object_ids)


def test_target_bbox_holds_the_target_pixel_and_is_clipped_to_the_frame():
    rep = replay_episode(episode(fetch_apple()), LAYOUT)
    for s in rep.states:
        assert (s.target_bbox is None) == (s.target_xy is None)
        if s.target_bbox is not None:
            u1, v1, u2, v2 = s.target_bbox
            assert 0 <= u1 < u2 <= 300 and 0 <= v1 < v2 <= 300
            u, v = s.target_xy
            assert u1 - 1e-6 <= u <= u2 + 1e-6 and v1 - 1e-6 <= v <= v2 + 1e-6
    assert rep.states[1].target_bbox is not None and rep.states[3].target_bbox is None


def test_slices_lie_where_the_calibration_puts_them():
    from replay.objects import calibration, slice_offset

    fit = calibration()["slices"]["TomatoSliced"]
    i = max(range(len(fit["offsets"])), key=lambda j: fit["n"][j] if fit["offsets"][j] else -1)
    ep = episode(
        [
            low("RotateRight", 0),
            low("PickupObject", 0, KNIFE),
            low("SliceObject", 0, MUG.replace("Mug", "Tomato")),
        ],
        poses=[
            {"objectName": "Tomato_1", "position": {"x": 1.0, "y": 0.9, "z": 0.2}, "rotation": {"y": 90}},
            {"objectName": "Knife_2", "position": {"x": 1.0, "y": 0.91, "z": -0.2}, "rotation": {"y": 0}},
        ],
    )
    s = SceneStateOf(ep)
    for la in ep.low_actions:
        s.apply(la.idx, la.action, la.object_id, la.receptacle_object_id, follow_poses(ep)[la.idx])
    parent = s.objs["Tomato|+01.00|+00.90|+00.20"]
    piece = s.objs[f"Tomato|+01.00|+00.90|+00.20|TomatoSliced_{i}"]
    want = parent.pivot + parent.rot @ slice_offset("TomatoSliced", i)
    assert piece.pivot == pytest.approx(want)
    assert np.linalg.norm(piece.pivot - parent.pivot) > 0.005  # not at the parent's pivot


def test_scene_rows_name_every_placed_instance_and_the_unplaced_types():
    rep = replay_episode(episode(fetch_apple()), LAYOUT)
    assert {APPLE, MUG, KNIFE, FRIDGE, COUNTER} <= set(rep.object_ids)
    assert list(rep.object_ids) == sorted(rep.object_ids)
    # object_poses holds every Apple, Mug and Knife; Window, Fridge and CounterTop are static
    assert rep.unplaced_types == ("CounterTop", "Fridge", "Window")
    from replay.objects import REPLAY_MODEL_VERSION

    assert rep.model_version == REPLAY_MODEL_VERSION


def test_the_box_fit_recovers_a_known_box_from_its_projections():
    """Evidence made from a known box (random rotations and views, recorded boxes rounded to
    pixels as ALFRED's are): the fit, started from the wrong footprint, finds the box again."""
    import pyarrow as pa

    from replay import calibrate

    rng = np.random.default_rng(0)
    size, centre = np.array([0.30, 0.03, 0.06]), np.array([0.0, 0.02, 0.0])
    rows = []
    while len(rows) < 120:
        pose = [0.0, 0.9, 0.0, float(rng.choice([0, 90, 180, 270])), float(rng.choice([30, 45, 60]))]
        eye, cam = camera.frames(np.array([pose]))
        # an object 0.5-1.2 m ahead, below the eye, turned at random about y
        ahead = eye[0] + cam[0, 2] * rng.uniform(0.5, 1.2) + cam[0, 0] * rng.uniform(-0.2, 0.2)
        pivot, euler = ahead, [0.0, float(rng.uniform(0, 360)), 0.0]
        rot = calibrate.rotation(*euler)
        b = camera.project_boxes((pivot + rot @ centre)[None], ((rot * size / 2).T)[None], eye, cam)[0]
        if not np.all(np.isfinite(b)) or b.min() <= 2 or b.max() >= 297:
            continue
        rec = [int(np.floor(b[0])), int(np.floor(b[1])), int(np.ceil(b[2])) - 1, int(np.ceil(b[3])) - 1]
        rows.append({"pivot": list(pivot), "euler": euler, "pose": pose, "bbox": rec, "piece": -1})
    s = calibrate._Samples(pa.Table.from_pylist(rows))
    p, _ = calibrate.fit_box(s, size[[2, 1, 0]] * 1.5, np.zeros(3))
    assert np.exp(p[:3]) == pytest.approx(size, rel=0.15)
    assert calibrate._median_iou(s, np.exp(p[:3]), p[3:]) > 0.85


def test_shipped_calibration_has_its_provenance():
    from replay.calibrate import MIN_SAMPLES
    from replay.objects import MOVABLE, REPLAY_MODEL_VERSION, calibration

    cal = calibration()
    assert cal["replay_model_version"] == REPLAY_MODEL_VERSION
    assert cal["fitted_on"]["split"] == "train"
    assert set(cal["fitted_on"]["alfred_sha256"]) >= {"json_2.1.0_train.tar.zst", "layouts_splits.tar.zst"}
    assert all(len(v) == 64 for v in cal["fitted_on"]["alfred_sha256"].values())
    for t, fit in cal["types"].items():
        assert fit["n"] >= MIN_SAMPLES and len(fit["size"]) == 3 and min(fit["size"]) > 0
        assert fit["median_iou_fit"] >= fit["median_iou_hand"] - 0.02, t
        if t not in MOVABLE:  # a static box is kept only where the valid splits agree
            assert fit["valid"]["median_iou_fit"] > fit["valid"]["median_iou_hand"], t


def test_evidence_rows_hold_what_the_fit_needs():
    from replay.calibrate import episode_evidence

    ep = episode(fetch_apple())
    rows = episode_evidence(ep, LAYOUT)
    pick = [r for r in rows if r["action"] == "PickupObject"]
    assert len(pick) == 1 and pick[0]["object_id"] == APPLE and pick[0]["bbox"] == [100, 100, 140, 140]
    assert pick[0]["movable"] and not pick[0]["moved"] and pick[0]["piece"] == -1
    assert pick[0]["pose"] == follow_poses(ep)[1].tolist()
    rep = replay_episode(ep, LAYOUT)
    assert tuple(pick[0]["model_bbox"]) == rep.states[1].target_bbox  # the same box the table holds


def test_cli_calibrate_has_help_with_an_example():
    from typer.testing import CliRunner

    from replay.cli import app

    r = CliRunner().invoke(app, ["calibrate", "--help"])
    assert r.exit_code == 0 and "Example" in r.output and "replay calibrate --alfred" in r.output


def test_a_backend_that_lists_no_instances_vouches_for_no_type():
    from replay.base import EpisodeReplay

    rep = EpisodeReplay("e", "valid_seen", "FloorPlan7", ("Apple", "Mug"), "cache", ())
    assert rep.unplaced_types == ("Apple", "Mug") and rep.object_ids == ()


def test_written_out_sums_give_the_floats_of_numpys_own_sum():
    # pairs_in_view's sums of three products, written out so that no reduction runs per pair,
    # must round as the reduction it replaced did: the states tables are compared byte for byte
    rng = np.random.default_rng(7)
    v, m = rng.normal(size=(5000, 3)) * 3, rng.normal(size=(5000, 3, 3))
    assert np.array_equal(camera._rows_dot(v, m), (v[:, None, :] * m).sum(axis=2))
    assert np.array_equal(camera._sum3(v * v), (v * v).sum(axis=1))
