"""Episode parsing: real trajectories parse; each kind of damage names its file and field."""

from __future__ import annotations

import copy

import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qagen.sources.episode import Episode, EpisodeError, parse_episode


def small_traj() -> dict:
    """A hand-made two-step trajectory in ALFRED's layout."""
    return {
        "task_id": "trial_T0000_test",
        "task_type": "pick_and_place_simple",
        "pddl_params": {"object_target": "Mug", "parent_target": "Shelf"},
        "scene": {
            "floor_plan": "FloorPlan1",
            "scene_num": 1,
            "init_action": {"action": "TeleportFull", "x": 1.0, "y": 0.9, "z": -1.5, "rotation": 90,
                            "horizon": 30},
            "object_poses": [{"objectName": "Mug_aa11", "position": {"x": 1.5, "y": 0.9, "z": -1.5},
                              "rotation": {"x": 0, "y": 0, "z": 0}}],
            "object_toggles": [],
            "dirty_and_empty": False,
            "random_seed": 7,
        },
        "plan": {
            "high_pddl": [
                {"discrete_action": {"action": "GotoLocation", "args": ["mug"]}, "high_idx": 0,
                 "planner_action": {"action": "GotoLocation", "location": "loc|5|-6|1|30"}},
                {"discrete_action": {"action": "PickupObject", "args": ["mug"]}, "high_idx": 1,
                 "planner_action": {"action": "PickupObject", "objectId": "Mug|+01.50|+00.90|-01.50"}},
                {"discrete_action": {"action": "NoOp", "args": []}, "high_idx": 2,
                 "planner_action": {"action": "End", "value": 1}},
            ],
            "low_actions": [
                {"api_action": {"action": "MoveAhead", "forceAction": True, "moveMagnitude": 0.25},
                 "discrete_action": {"action": "MoveAhead_25", "args": {}}, "high_idx": 0},
                {"api_action": {"action": "PickupObject", "objectId": "Mug|+01.50|+00.90|-01.50"},
                 "discrete_action": {"action": "PickupObject", "args": {"bbox": [140, 150, 160, 170],
                                                                        "mask": [[1, 2]]}},
                 "high_idx": 1},
            ],
        },
        "images": [{"high_idx": 0, "image_name": "000000000.png", "low_idx": 0}],
        "turk_annotations": {"anns": [{"task_desc": "Pick up the mug.",
                                       "high_descs": ["Walk to the mug.", "Pick up the mug."]}]},
    }


def test_small_trajectory_round_trips():
    ep = parse_episode(orjson.dumps(small_traj()), "train", "task/trial_T0000_test", "mem")
    assert ep.episode_id == "trial_T0000_test"
    assert [s.action for s in ep.steps] == ["GotoLocation", "PickupObject"]
    assert ep.low_actions[1].bbox == (140, 150, 160, 170)
    assert "mask" not in str(ep.to_dict())  # masks are dropped: they are most of the bytes
    assert Episode.from_json(ep.to_json()) == ep


@pytest.mark.parametrize(
    ("damage", "field"),
    [
        (lambda d: d.pop("plan"), "plan"),
        (lambda d: d["scene"].pop("init_action"), "scene.init_action"),
        (lambda d: d["scene"]["init_action"].update(x="one"), "scene.init_action.x"),
        (lambda d: d["plan"]["low_actions"][0]["api_action"].update(action="Fly"),
         "plan.low_actions[0].api_action.action"),
        (lambda d: d["plan"]["low_actions"][1]["api_action"].pop("objectId"),
         "plan.low_actions[1].api_action.objectId"),
        (lambda d: d["plan"]["low_actions"][1].update(high_idx=9), "plan.low_actions[1].high_idx"),
        (lambda d: d["plan"]["high_pddl"][0]["planner_action"].update(location="loc|1"),
         "plan.high_pddl[0].planner_action.location"),
        (lambda d: d["turk_annotations"]["anns"][0].update(high_descs=[1, 2]),
         "turk_annotations.anns[0].high_descs[0]"),
        (lambda d: d["scene"]["object_poses"][0]["position"].pop("y"), "scene.object_poses[0].position.y"),
        (lambda d: d["scene"].update(scene_num=True), "scene.scene_num"),
        (lambda d: d["plan"]["low_actions"][1]["discrete_action"].update(args="bbox"),
         "plan.low_actions[1].discrete_action.args"),
    ],
)
def test_damage_names_the_field(damage, field):
    d = copy.deepcopy(small_traj())
    damage(d)
    with pytest.raises(EpisodeError) as e:
        parse_episode(orjson.dumps(d), "train", "t", "some/traj_data.json")
    assert e.value.field == field
    assert "some/traj_data.json" in str(e.value)


def test_damage_says_what_is_wrong():
    d = copy.deepcopy(small_traj())
    d["scene"]["init_action"]["x"] = "one"
    with pytest.raises(EpisodeError) as e:
        parse_episode(d, "train", "t", "f.json")  # a loaded dict is checked the same way
    assert e.value.reason == "scene.init_action.x: expected float, got str"
    d["scene"]["init_action"].pop("x")
    with pytest.raises(EpisodeError) as e:
        parse_episode(orjson.dumps(d), "train", "t", "f.json")
    assert e.value.reason == "scene.init_action.x: missing"
    with pytest.raises(EpisodeError) as e:
        parse_episode(b"[1, 2]", "train", "t", "f.json")
    assert e.value.reason == "<file>: expected object, got array"


def test_truncated_and_non_utf8_bytes():
    raw = orjson.dumps(small_traj())
    with pytest.raises(EpisodeError, match="invalid JSON"):
        parse_episode(raw[: len(raw) // 2], "train", "t", "f.json")
    with pytest.raises(EpisodeError, match="not UTF-8"):
        parse_episode(raw.replace(b"Pick up the mug.", b"Pick up the m\xffg."), "train", "t", "f.json")


@pytest.mark.alfred
def test_every_valid_trajectory_parses(alfred):
    n = 0
    for split in ("valid_seen", "valid_unseen"):
        for raw in alfred.iter_split(split):
            ep = parse_episode(raw.data, split, raw.task_path, raw.source)
            assert ep.steps and ep.low_actions
            # to_json skips asdict's copies; its bytes are still those of the sorted to_dict
            assert ep.to_json() == orjson.dumps(ep.to_dict(), option=orjson.OPT_SORT_KEYS)
            assert ep.task_path.endswith(ep.episode_id)
            n += 1
    assert n == 251 + 255


def _paths(node, path=()):
    """Every (path, value) of a JSON tree, the root included."""
    yield path, node
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        yield from _paths(v, (*path, k))


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4),
    max_leaves=8,
)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_any_damage_is_an_episode_error_or_an_episode(data):
    """Replacing or removing any one node of a trajectory never raises anything but
    EpisodeError (ingest quarantines those; anything else would stop the whole run)."""
    d = copy.deepcopy(small_traj())
    paths = [p for p, _ in _paths(d) if p]
    path = data.draw(st.sampled_from(paths))
    parent = d
    for k in path[:-1]:
        parent = parent[k]
    if isinstance(parent, dict) and data.draw(st.booleans()):
        del parent[path[-1]]
    else:
        parent[path[-1]] = data.draw(_JSON)
    try:
        ep = parse_episode(orjson.dumps(d), "train", "t", "f.json")
    except EpisodeError as e:
        assert e.field and e.message
    else:
        assert Episode.from_json(ep.to_json()) == ep



@pytest.mark.parametrize(("images", "want"), [
    (None, []),  # no images: none to name
    ([], []),
    ([{"low_idx": 0, "image_name": "000000000.png"}], [(0, "000000000.png")]),
    ("oops", None),  # images that do not decode: the episode as it is, no frames
    ([{"low_idx": "zero"}], None),
])
def test_the_episode_and_its_images_in_one_decode(images, want):
    """Ingest decodes a file once for the episode and its frames: the same Episode as
    parse_episode, its images where they decode."""
    from qagen.sources.episode import parse_episode_and_images

    d = small_traj()
    d.pop("images", None)
    if images is not None:
        d["images"] = images
    data = orjson.dumps(d)
    ep, got = parse_episode_and_images(data, "train", "t/x", "src")
    assert ep == parse_episode(data, "train", "t/x", "src") and got == want
    with pytest.raises(EpisodeError):  # the episode's own errors as they are
        parse_episode_and_images(orjson.dumps(dict(d, plan=None)), "train", "t/x", "src")
