"""qagen.release.audit_context: the baselines that know only where an episode happened."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qagen.plumbing.rooms import room_type, scene_num
from qagen.release import audit as audit_mod
from qagen.release.audit_context import CONTEXT_BASELINES, CONTEXT_WORDS, context_summary_markdown

from ...extras import need
from ..release_synth import RELEASE_V1, row, write_release, write_rows

TYPES = ["apple", "mug", "towel", "pillow", "soap bar", "laptop", "knife", "plate"]
# Each type is present in two of the four room types: across rooms every question is "yes" as
# often as "no" (the text alone learns nothing), within a room the answer is nearly fixed.
ROOM_TYPES = {0: TYPES[0:4], 2: TYPES[2:6], 3: TYPES[4:8], 4: TYPES[6:8] + TYPES[0:2]}
SCENES = {
    0: ["FloorPlan1", "FloorPlan2"],
    2: ["FloorPlan201", "FloorPlan202"],
    3: ["FloorPlan301", "FloorPlan302"],
    4: ["FloorPlan401", "FloorPlan402"],
}
UNSEEN = {0: ["FloorPlan10"], 2: ["FloorPlan210"], 3: ["FloorPlan310"], 4: ["FloorPlan410"]}


def _placed(r, scene):
    return {**r, "scene": scene}


def _room_leak_rows(split, n, rng, scenes):
    rows = []
    for i in range(n):
        room = [0, 2, 3, 4][i % 4]
        scene = scenes[room][int(rng.integers(len(scenes[room])))]
        ep = f"{split}_{i:04d}"
        for k, t in enumerate(TYPES):
            truth = t in ROOM_TYPES[room]
            ans = "yes" if truth != (rng.random() < 0.05) else "no"
            rows.append(_placed(row(split, ep, "object_yes_no", k, f"did you see a {t}?", ans), scene))
        here = [t for t in TYPES if t in ROOM_TYPES[room]]
        away = [t for t in TYPES if t not in ROOM_TYPES[room]]
        for k in range(4):
            a, b = here[int(rng.integers(len(here)))], away[int(rng.integers(len(away)))]
            opts = [a, b] if rng.random() < 0.5 else [b, a]
            q = f"did you see a {opts[0]} or a {opts[1]}?"
            rows.append(_placed(row(split, ep, "object_either_or", k, q, a, choices=opts), scene))
    return rows


@pytest.fixture(scope="module")
def room_leak(tmp_path_factory):
    need("audit")
    rng = np.random.default_rng(0)
    by_split = {
        "train": _room_leak_rows("train", 400, rng, SCENES),
        "valid_seen": _room_leak_rows("valid_seen", 120, rng, SCENES),
        "valid_unseen": _room_leak_rows("valid_unseen", 120, rng, UNSEEN),
    }
    path = write_rows(tmp_path_factory.mktemp("leak") / "r", by_split)
    return path, audit_mod.audit(path)


def test_room_type_of_a_scene():
    assert [
        room_type(s) for s in ("FloorPlan1", "FloorPlan30", "FloorPlan201", "FloorPlan330", "FloorPlan401")
    ] == [0, 0, 2, 3, 4]
    assert scene_num("FloorPlan12_physics") == 12
    with pytest.raises(ValueError, match="'Kitchen1' is not of the form FloorPlanN"):
        room_type("Kitchen1")


def test_a_row_without_a_room_is_a_clean_error(tmp_path):
    need("audit")
    from typer.testing import CliRunner

    from qagen.cli import app

    rows = {
        s: [_placed(row(s, "e", "object_yes_no", 0, "q", "no"), "Kitchen")] for s in ("train", "valid_seen")
    }
    res = CliRunner().invoke(
        app, ["audit", str(write_rows(tmp_path / "r", rows)), "--eval-splits", "valid_seen"]
    )
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert "column scene: scene 'Kitchen' is not of the form FloorPlanN" in res.output


def test_baselines_on_a_hand_made_release(tmp_path):
    need("audit")
    q, e = "object_yes_no", "object_either_or"
    k1, k2, b1 = "FloorPlan1", "FloorPlan2", "FloorPlan401"
    train = [
        _placed(row("train", f"t{i}", q, 0, "did you see a mug?", a), s)
        for i, (a, s) in enumerate([("yes", k1), ("yes", k1), ("no", k2), ("no", b1), ("no", b1)])
    ]
    train += [_placed(row("train", "u", q, 1, "did you see a towel?", "yes"), b1)]
    # Either/or: in kitchens "apple" is the answer both times it is offered, "mug" once of three.
    train += [
        _placed(row("train", "v", e, k, "x", a, choices=c), k1)
        for k, (a, c) in enumerate(
            [("apple", ["apple", "mug"]), ("apple", ["mug", "apple"]), ("mug", ["mug", "pen"])]
        )
    ]
    evals = [
        _placed(
            row("valid_seen", "a", q, 0, "did you see a mug?", "yes"), k1
        ),  # scene k1: yes; kitchen: yes 2:1
        _placed(row("valid_seen", "b", q, 0, "did you see a mug?", "no"), k2),  # scene k2: no
        _placed(
            row("valid_seen", "c", q, 0, "did you see a towel?", "yes"), k1
        ),  # not asked in kitchens: text
        _placed(row("valid_seen", "d", e, 0, "y", "apple", choices=["mug", "apple"]), k2),
        _placed(row("valid_seen", "d", e, 1, "z", "pen", choices=["pen", "mug"]), k2),
    ]
    r = audit_mod.audit(
        write_rows(tmp_path / "r", {"train": train, "valid_seen": evals}), eval_splits=["valid_seen"]
    )
    c = r["qtypes"][q]["splits"]["valid_seen"]["context"]["accuracy"]
    # room: mug in a kitchen -> yes (2:1), towel never asked in a kitchen -> its question majority (yes).
    assert c["room_majority"] == pytest.approx(2 / 3, abs=1e-4)
    # scene: k1 mug -> yes, k2 mug -> no, k1 towel -> back to the room, then the text: yes.
    assert c["scene_majority"] == 1.0
    assert c["room_option_prior"] is None
    eo = r["qtypes"][e]["splits"]["valid_seen"]["context"]["accuracy"]
    # Kitchen rates: apple 2/2, mug 1/3, pen 0/1: apple (right), then mug over pen (wrong).
    assert eo["room_option_prior"] == 0.5
    assert set(c) == set(CONTEXT_BASELINES)


def test_room_leak_is_invisible_to_text_and_caught_by_context(room_leak):
    need("audit")
    _, room_leak = room_leak
    for split in ("valid_seen", "valid_unseen"):
        yn = room_leak["qtypes"]["object_yes_no"]["splits"][split]
        eo = room_leak["qtypes"]["object_either_or"]["splits"][split]
        assert yn["best"] <= 0.62 and eo["best"] <= 0.65, (split, yn["accuracy"], eo["accuracy"])
        assert yn["context"]["room_best"] >= 0.9 and yn["context"]["meets_target"] is False
        assert eo["context"]["accuracy"]["room_option_prior"] >= 0.9
        assert eo["context"]["room_best"] >= 0.9 and eo["context"]["meets_target"] is False
    # valid_unseen scenes are not train scenes: the scene baseline is the room baseline there.
    u = room_leak["qtypes"]["object_yes_no"]["splits"]["valid_unseen"]["context"]["accuracy"]
    assert u["scene_majority"] == u["room_majority"]
    assert room_leak["passed"] is False
    assert {(m["qtype"], m["split"]) for m in room_leak["context_missed"]} == {
        (q, s) for q in ("object_yes_no", "object_either_or") for s in ("valid_seen", "valid_unseen")
    }


def test_clean_corpus_has_no_context_miss(tmp_path):
    need("audit")
    r = audit_mod.audit(
        write_release(tmp_path / "r", {"train": 1000, "valid_seen": 400, "valid_unseen": 400})
    )
    assert r["context_missed"] == [] and r["passed"]


def test_markdown_tables(room_leak):
    need("audit")
    _, room_leak = room_leak
    md = audit_mod.audit_markdown(room_leak)
    assert "Context baselines" in md and "| object_yes_no | valid_seen |" in md.split("Context baselines")[1]
    assert "Room baselines over their target: `object_yes_no` on `valid_seen`" in md
    summary = context_summary_markdown(room_leak, ["object_yes_no", "object_either_or"])
    c = room_leak["qtypes"]["object_either_or"]["splits"]["valid_unseen"]["context"]
    assert f"{c['best']:.3f} ({CONTEXT_WORDS[c['best_baseline']]}) |" in summary.splitlines()[-1]
    # JSON round trip (what the card reads) gives the same text.
    assert audit_mod.audit_markdown(json.loads(json.dumps(room_leak, sort_keys=True))) == md


def test_command_writes_the_context_tables_into_audit_json_and_the_card(room_leak):
    need("audit")
    from typer.testing import CliRunner

    from qagen.cli import app

    path, result = room_leak
    res = CliRunner().invoke(app, ["audit", str(path), "--write-card", "--check"])
    assert res.exit_code == 1  # room baselines over target fail the check
    written = json.loads((path / "audit.json").read_text())
    assert written["context_missed"] == result["context_missed"]
    card = (path / "README.md").read_text().split("## Leakage audit\n", 1)[1]
    assert "Context baselines" in card and "| object_either_or | valid_unseen | " in card
    assert "Room baselines over their target" in card


@pytest.mark.slow
@pytest.mark.skipif(not (RELEASE_V1 / "manifest.json").exists(), reason="releases/v1 not built yet")
def test_releases_v1_answers_follow_from_the_room():
    """The first measurement on releases/v1: the place alone answers most questions."""
    need("audit")
    r = audit_mod.audit(RELEASE_V1)
    best = {(q, s): e["splits"][s]["context"] for q, e in r["qtypes"].items() for s in e["splits"]}
    assert best[("object_yes_no", "valid_seen")]["accuracy"]["scene_majority"] >= 0.98
    assert best[("object_yes_no", "valid_unseen")]["accuracy"]["room_majority"] == pytest.approx(
        0.778, abs=0.005
    )
    for s, want in (("valid_seen", 0.986), ("valid_unseen", 0.948)):
        assert best[("object_either_or", s)]["accuracy"]["room_option_prior"] == pytest.approx(
            want, abs=0.005
        )
    assert best[("complex_action_yes_no", "valid_seen")]["accuracy"]["room_bow_logreg"] == pytest.approx(
        0.767, abs=0.006
    )
    assert r["passed"] is False and len(r["context_missed"]) == 10
