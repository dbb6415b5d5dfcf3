"""v2's rules for negatives: plausible for the room, surely unseen in the scene, never confusable
with what was seen; priors per room type; the answer checks re-derive them."""

from __future__ import annotations

import pytest

from qagen.corpus.confusable import confusable, confusable_with
from qagen.corpus.generate import episode_rng, generate
from qagen.corpus.priors import PRIORS_VERSION, Priors
from qagen.corpus.questions import CheckContext, object_negatives
from qagen.corpus.questions.actions import names_step
from qagen.corpus.visibility import Visibility
from qagen.release.rederive import check_row, split_sentences

from ..qa_synth import fitted, write_replay


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    root = write_replay(tmp_path_factory.mktemp("replay"))
    splits, pri, pools = fitted(root)
    out = []
    for s, se in splits.items():
        for ep, vis, facts in se.usable:
            rows = generate(ep, vis, episode_rng(0, ep.episode_id), 10, priors=pri, pool=pools[s],
                            facts=facts)
            out.append((s, ep, vis, facts, rows))
    return splits, pri, out


def _negatives(vis, rows):
    """(row, type) of every object negative asked: a "no" or an either/or distractor."""
    for r in rows:
        if r["qtype"] == "object_yes_no" and r["answer"] == "no":
            yield r, r["objects"][0]
        elif r["qtype"] == "object_either_or":
            yield r, next(t for t in r["objects"] if t not in vis.seen)


def test_fixture_has_near_but_not_visible_and_unplaced_types(synth):
    _, _, out = synth
    assert all(v.near is not None and v.seen <= v.near for _, _, v, _, _ in out)
    assert sum(len(v.near - v.seen) for _, _, v, _, _ in out) > 20
    assert sum(len(v.unplaced) for _, _, v, _, _ in out) > 20


def test_an_in_scene_near_but_not_visible_type_is_never_a_negative(synth):
    _, _, out = synth
    in_scene = 0
    for _, _, vis, _, rows in out:
        for r, t in _negatives(vis, rows):
            assert t not in vis.near, (r["question_id"], t)
            assert t not in vis.unplaced, (r["question_id"], t)
            in_scene += t in vis.scene
    assert in_scene > 50  # surely-unseen types of the scene are asked, and preferred


def test_object_negatives_rules_on_one_scene():
    vis = Visibility("e", seen=frozenset({"Mug", "CounterTop"}),
                     scene=frozenset({"Mug", "CounterTop", "Apple", "Egg", "Cabinet", "Cup"}),
                     near=frozenset({"Mug", "CounterTop", "Egg"}), unplaced=frozenset({"Cabinet"}),
                     scene_name="FloorPlan3")
    universe = ("Apple", "Bowl", "Cabinet", "Cup", "Egg", "Fork", "Mug", "CounterTop")
    neg = object_negatives(vis, universe)
    assert "Apple" in neg  # in the scene, position known, never near: surely unseen
    assert "Egg" not in neg  # near the view: maybe seen
    assert "Cabinet" not in neg  # no known position: never a negative in its own scene
    assert "Cup" not in neg and "Cup" in confusable_with("Mug")  # a mug was seen
    assert {"Bowl", "Fork"} <= set(neg)  # of the room type, absent from the scene
    assert not {"Mug", "CounterTop"} & set(neg)
    # A replay without near_objects is sure of nothing in the scene.
    old = Visibility("e", vis.seen, vis.scene, scene_name="FloorPlan3")
    assert not set(object_negatives(old, universe)) & vis.scene


def test_confusable_either_or_pairs_never_happen(synth):
    _, _, out = synth
    pairs = [r["objects"] for _, _, _, _, rows in out for r in rows if r["qtype"] == "object_either_or"]
    assert len(pairs) > 100
    assert not [p for p in pairs if confusable(*p)]


def test_negatives_come_from_the_room_type(synth):
    _, pri, out = synth
    rooms = {v.room for _, _, v, _, _ in out}
    assert rooms == {0, 3, 4} and set(pri.rooms) == rooms
    for _, _, vis, _, rows in out:
        room = pri.room(vis.room)
        for _, t in _negatives(vis, rows):
            assert t in room.object_universe
        for r in rows:
            if r["qtype"] == "simple_action_yes_no" and r["answer"] == "no":
                assert r["question"][len("did you "):-1] in room.step_counts


def test_complex_questions_name_their_step_object(synth):
    _, _, out = synth
    n = 0
    for _, _, _, facts, rows in out:
        for r in rows:
            if r["qtype"] == "complex_action_yes_no" and r["answer"] == "yes":
                j = next(j for j, s in enumerate(facts.steps) if s.high_idx == r["high_idx"])
                assert names_step(r["question"][len("did you "):-1], facts.steps[j])
                n += 1
    assert n > 50


def test_priors_per_room_round_trip_and_refuse_v1(synth):
    _, pri, _ = synth
    again = Priors.from_json(pri.to_json())
    assert again.to_json() == pri.to_json() and PRIORS_VERSION == "2"
    v1 = {"priors_version": "1", "max_per_type": 10, "n_episodes": 1, "object_seen": {}, "step_counts": {},
          "step_verbs": {}, "object_weights": {}, "step_weights": {}}
    with pytest.raises(ValueError, match="priors version"):
        Priors.from_json(v1)
    with pytest.raises(ValueError, match="room type 2"):
        pri.room(2)


def test_rederive_catches_tampered_v2_answers(synth):
    splits, pri, out = synth
    sentences = {s: split_sentences(se) for s, se in splits.items()}
    caught = {"near": 0, "confusable": 0, "other room": 0}
    for s, _, vis, facts, rows in out:
        c = CheckContext(facts, vis, pri.room(vis.room), sentences[s].get(vis.room, {}))
        assert all(check_row(r, c) is None for r in rows)  # the untouched rows pass
        no = next((r for r in rows if r["qtype"] == "object_yes_no" and r["answer"] == "no"), None)
        if no is None:
            continue
        for t in sorted(vis.near - vis.seen):
            bad = {**no, "objects": [t], "question": f"was there {_article(t)}?"}
            assert "no object negative" in check_row(bad, c)
            caught["near"] += 1
            break
        eo = next(r for r in rows if r["qtype"] == "object_either_or")
        seen_t = next(t for t in eo["objects"] if t in vis.seen)
        partner = sorted(confusable_with(seen_t) - vis.seen)
        if partner:
            bad = _either_or(eo, seen_t, partner[0])
            assert check_row(bad, c) is not None
            caught["confusable"] += 1
        others = {t for r in pri.rooms if r != vis.room for t in pri.rooms[r].object_universe}
        foreign = sorted(others - set(pri.room(vis.room).object_universe) - vis.scene)
        if foreign:
            bad = {**no, "objects": [foreign[0]], "question": f"was there {_article(foreign[0])}?"}
            assert "no object negative" in check_row(bad, c)
            caught["other room"] += 1
    assert caught["near"] > 5 and caught["other room"] > 5 and caught["confusable"] >= 3, caught


def _article(t: str) -> str:
    from qagen.corpus.questions import type_phrase
    from qagen.plumbing.text import with_article

    return with_article(type_phrase(t))


def _either_or(r, seen_t, other):
    from qagen.corpus.questions import type_phrase

    opts = [seen_t, other]
    words = [type_phrase(t) for t in opts]
    return {**r, "objects": opts, "choices": words, "answer": type_phrase(seen_t),
            "question": f"was there {_article(seen_t)} or {_article(other)}?"}
