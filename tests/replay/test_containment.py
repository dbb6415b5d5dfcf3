"""What closed containers hide, and the three states of a type it gives: hand-made scenes (a
keychain on a dresser top, a tomato in a fridge never opened, a cup in a cabinet never opened)
and the grading of the inference against the expert's pickups."""

from __future__ import annotations

import pytest

from qagen.corpus.visibility import SURELY_SEEN, SURELY_UNSEEN, UNCERTAIN, Visibility
from replay.base import SceneLayout
from replay.containment import (
    INTERIOR_MARGIN,
    TRUSTED_CONTAINERS,
    containment_table,
    fit_interiors,
    interiors,
    pickup_evidence,
    trusted_types,
)
from replay.geometry import replay_episode

from .handmade import FRIDGE, episode, low

DRAWER = "Drawer|+00.00|+00.70|+01.00"  # in a dresser whose top is at 0.80 m, 1 m ahead
DRESSER = "Dresser|+00.00|+00.00|+01.00"
CABINET = "Cabinet|+00.00|+01.00|+01.00"
POSE = (0.0, 0.25, 0.0, 30.0)  # where ALFRED stores the agent that works each of them
DRESSER_ROOM = SceneLayout("FloorPlan7", ("Dresser", "Drawer", "KeyChain"), {DRAWER: POSE})
FRIDGE_ROOM = SceneLayout("FloorPlan7", ("Fridge", "Tomato"), {FRIDGE: POSE})
CABINET_ROOM = SceneLayout("FloorPlan7", ("Cabinet", "Cup"), {CABINET: POSE})


def _pose(name, x, y, z):
    return {"objectName": name, "position": {"x": x, "y": y, "z": z}, "rotation": {"x": 0, "y": 0, "z": 0}}


def _visibility(rep) -> Visibility:
    seen = {t for s in rep.states for t in s.visible_types}
    near = {i.split("|", 1)[0] for s in rep.states for i in s.near_object_ids}
    return Visibility(rep.episode_id, frozenset(seen), frozenset(rep.object_types),
                      near=frozenset(near | seen),
                      unplaced=frozenset(rep.unplaced_types), scene_name="FloorPlan7")


def _replay(poses, lows, layout):
    return replay_episode(episode(lows, poses=poses), layout)


def _look(n=2):
    return [low("LookDown", 0)] + [low("LookUp", 0)] * (n - 1)


def test_a_keychain_on_a_dresser_top_is_not_in_its_drawer_and_is_surely_seen():
    # v2's guess (the drawer's box widened 2 cm up) took it for the drawer's contents
    rep = _replay([_pose("KeyChain_1", 0.0, 0.81, 1.0)], _look(), DRESSER_ROOM)
    key = "KeyChain|+00.00|+00.81|+01.00"
    assert key in rep.states[0].visible_object_ids
    assert _visibility(rep).state("KeyChain") == SURELY_SEEN


def test_a_keychain_inside_the_drawer_is_hidden_until_it_is_opened():
    lows = [low("LookDown", 0), low("OpenObject", 0, DRAWER), low("LookUp", 0)]
    rep = _replay([_pose("KeyChain_1", 0.0, 0.65, 1.0)], lows, DRESSER_ROOM)
    key = "KeyChain|+00.00|+00.65|+01.00"
    assert key not in rep.states[0].visible_object_ids and key not in rep.states[1].visible_object_ids
    assert key in rep.states[2].visible_object_ids


def test_a_tomato_in_a_fridge_never_opened_is_surely_unseen():
    assert "Fridge" in TRUSTED_CONTAINERS
    rep = _replay([_pose("Tomato_1", 0.0, 1.2, 1.0)], _look(3), FRIDGE_ROOM)
    assert "Fridge" in {t for s in rep.states for t in s.visible_types}  # it looked at the fridge
    assert all("Tomato|+00.00|+01.20|+01.00" not in s.near_object_ids for s in rep.states)
    vis = _visibility(rep)
    assert vis.state("Tomato") == SURELY_UNSEEN and vis.state("Fridge") == SURELY_SEEN


def test_a_cup_in_a_cabinet_never_opened_is_uncertain():
    assert "Cabinet" not in TRUSTED_CONTAINERS  # its inferred contents may be on the shelf beside it
    cup = "Cup|+00.00|+00.70|+01.10"
    rep = _replay([_pose("Cup_1", 0.0, 0.70, 1.10)], _look(3), CABINET_ROOM)
    assert any(cup in s.near_object_ids for s in rep.states)
    assert all(cup not in s.visible_object_ids for s in rep.states)
    vis = _visibility(rep)
    assert vis.state("Cup") == UNCERTAIN
    counts = vis.state_counts(("Cup", "Mug", "Apple"))
    assert counts[SURELY_UNSEEN] == 2  # Mug and Apple: not in the scene
    assert sum(counts.values()) == len(vis.scene | {"Mug", "Apple"})


def test_the_shipped_interiors_tell_in_from_on_top():
    lo, hi = interiors()["Drawer"]
    assert lo[1] < 0 < hi[1] < 0.05  # a drawer's contents lie below its objectId position
    assert set(interiors()) >= {"Cabinet", "Drawer", "Fridge", "Microwave"}


def _row(split, inferred, open_, local=None):
    return {"split": split, "episode_id": "e", "object_id": "o", "type": "Apple",
            "inferred": inferred, "open": open_, "local": local or {}}


def test_the_table_grades_the_inference_by_what_was_open_at_the_first_pickup():
    f, c = "Fridge|+00.00|+00.00|+01.00", "Cabinet|+00.00|+01.00|+01.00"
    rows = [_row("train", f, [f]), _row("train", f, [f]), _row("train", c, []), _row("train", None, [c]),
            _row("train", c, [c])]
    t = containment_table(rows)["train"]
    assert t["Fridge"] == {"inferred": 2, "correct": 2, "precision": 1.0, "positives": 2, "found": 2,
                           "recall": 1.0}
    assert t["Cabinet"]["precision"] == 0.5 and t["Cabinet"]["recall"] == 0.5
    # trusted only where every split has evidence at the floor
    assert trusted_types({"train": t}) == []
    full = {s: t for s in ("train", "valid_seen", "valid_unseen")}
    assert trusted_types(full) == ["Fridge"]


def test_the_interior_fit_reads_train_only_and_needs_enough_pickups():
    c = "Cabinet|+00.00|+01.00|+01.00"
    rows = [_row("train", None, [c], {c: [0.01 * i, -0.3, 0.1]}) for i in range(20)]
    rows += [_row("valid_seen", None, [c], {c: [5.0, 5.0, 5.0]})]
    rows += [_row("train", None, ["Safe|+00.00|+00.00|+00.00"], {"Safe|+00.00|+00.00|+00.00": [0, 0, 0]})]
    fit = fit_interiors(rows)
    assert set(fit["types"]) == {"Cabinet"}  # one Safe pickup is too few
    b = fit["types"]["Cabinet"]
    assert b["n"] == 20 and b["low"][1] == pytest.approx(-0.33) and b["high"][0] < 0.25


def test_evidence_keeps_the_guess_the_pickup_correction_would_undo():
    # picked up with the fridge closed: the replay releases it; the evidence still shows the guess
    tomato = "Tomato|+00.00|+01.20|+01.00"
    ep = episode([low("PickupObject", 0, tomato)], poses=[_pose("Tomato_1", 0.0, 1.2, 1.0)])
    (r,) = pickup_evidence(ep, FRIDGE_ROOM)
    assert r["inferred"] == FRIDGE and r["open"] == []
    assert FRIDGE in r["local"]


def test_a_pickup_after_walking_away_from_an_open_fridge_is_not_from_it():
    # ALFRED's expert sometimes leaves a fridge open and walks to the counter: the knife it picks
    # up there is evidence of nothing inside the fridge; the apple taken where it stands is
    apple, knife = "Apple|+00.00|+01.20|+01.00", "Knife|+01.00|+00.91|-00.20"
    poses = [_pose("Apple_1", 0.0, 1.2, 1.0), _pose("Knife_1", 1.0, 0.91, -0.2)]
    lows = [low("OpenObject", 0, FRIDGE), low("PickupObject", 0, apple), low("PutObject", 0, apple, FRIDGE),
            low("RotateRight", 1), low("PickupObject", 1, knife)]
    ev = {r["object_id"]: r for r in pickup_evidence(episode(lows, poses=poses), FRIDGE_ROOM)}
    assert ev[apple]["open"] == [FRIDGE]
    assert ev[knife]["open"] == []  # the fridge is still open, but behind the agent


def test_a_trusted_interior_spans_every_pickup_from_it_and_an_untrusted_one_cuts_its_tails():
    f, c = "Fridge|+00.00|+00.00|+01.00", "Cabinet|+00.00|+01.00|+01.00"
    ys = [0.3 + 0.01 * i for i in range(100)] + [1.9]  # one far shelf: a tail
    rows = [_row("train", None, [f], {f: [0.0, y, 0.0]}) for y in ys]
    rows += [_row("train", None, [c], {c: [0.0, -y, 0.0]}) for y in ys]
    fit = fit_interiors(rows)["types"]
    assert fit["Fridge"]["high"][1] == pytest.approx(1.9 + INTERIOR_MARGIN, abs=1e-4)  # every pickup held
    assert fit["Fridge"]["low"][1] == pytest.approx(0.3 - INTERIOR_MARGIN, abs=1e-4)
    assert fit["Cabinet"]["low"][1] > -1.9  # untrusted: the 1 % tail is cut


CABINET_ABOVE = "Cabinet|+00.00|+02.00|+01.00"  # its interior reaches down into the fridge's top shelf
FRIDGE_AND_CABINET = SceneLayout("FloorPlan7", ("Fridge", "Cabinet", "Tomato"),
                                 {FRIDGE: POSE, CABINET_ABOVE: POSE})


def test_an_object_in_a_fridge_and_in_the_cabinet_above_it_is_in_the_fridge():
    # both interiors hold it; the fridge's (trusted: it holds exactly what the expert took out of
    # one) wins, so opening the cabinet does not show what the shut fridge holds
    tomato = "Tomato|+00.00|+01.50|+01.00"
    lo, hi = interiors()["Cabinet"]
    assert lo[1] < 1.5 - 2.0 < hi[1]  # inside the cabinet's interior too
    lows = [low("LookDown", 0), low("OpenObject", 0, CABINET_ABOVE), low("LookUp", 0), low("LookUp", 0)]
    rep = _replay([_pose("Tomato_1", 0.0, 1.5, 1.0)], lows, FRIDGE_AND_CABINET)
    assert all(tomato not in s.visible_object_ids and tomato not in s.near_object_ids for s in rep.states)
    taken = episode([low("OpenObject", 0, FRIDGE), low("PickupObject", 0, tomato)],
                    poses=[_pose("Tomato_1", 0.0, 1.5, 1.0)])
    (r,) = pickup_evidence(taken, FRIDGE_AND_CABINET)
    assert r["inferred"] == FRIDGE
