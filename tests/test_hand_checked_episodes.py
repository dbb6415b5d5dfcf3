"""Eight real ALFRED episodes whose facts were read by hand from their traj_data.json
(tests/fixtures/hand_checked_episodes.json): the plan in plain words, what the agent picked up, put
and acted on, and types the scene surely lacks. The newest release's answers about them must agree.

Nothing here asks the generator or its rules: the facts are written down, the answers are read
from the release (through ``read_split``, whichever config holds a column). The last test checks
the written facts against ALFRED's own files, so a typo in the fixture cannot pass unseen.
"""

from __future__ import annotations

import json
import re
import tarfile
from collections import Counter
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pytest

from qagen.plumbing.releases import release_dirs
from qagen.release.stats import read_split

ROOT = Path(__file__).resolve().parent.parent
FACTS = json.loads((ROOT / "tests" / "fixtures" / "hand_checked_episodes.json").read_text())["episodes"]
RELEASES = release_dirs(ROOT / "releases")
COLUMNS = ["episode_id", "qtype", "question", "answer", "choices", "objects", "high_idx"]


@pytest.fixture(scope="module")
def rows() -> dict[str, list[dict]]:
    """The newest release's rows of each hand-checked episode."""
    if not RELEASES:
        pytest.skip("no release under releases/")
    out: dict[str, list[dict]] = {}
    for split in sorted({f["split"] for f in FACTS}):
        ids = [f["episode_id"] for f in FACTS if f["split"] == split]
        t = read_split(RELEASES[-1], split, COLUMNS)
        for r in t.filter(pc.is_in(t["episode_id"], value_set=pa.array(ids))).to_pylist():
            out.setdefault(r["episode_id"], []).append(r)
    return out


def _each(rows, qtypes):
    """(facts, row) for every row of the named types, the count asserted > 0 by the caller."""
    return [(f, r) for f in FACTS for r in rows.get(f["episode_id"], []) if r["qtype"] in qtypes]


def test_the_fixture_is_five_to_ten_episodes_of_both_valid_splits(rows):
    assert 5 <= len(FACTS) <= 10 and {f["split"] for f in FACTS} == {"valid_seen", "valid_unseen"}
    assert all(len(f["steps"]) == len(f["high_pddl"]) for f in FACTS)
    assert set(rows) == {f["episode_id"] for f in FACTS}  # every episode has its rows
    assert all(len(r) >= 20 for r in rows.values())


def test_the_long_summary_is_the_plan_in_order(rows):
    got = _each(rows, {"long_summary"})
    assert len(got) == len(FACTS)
    for f, r in got:
        assert r["answer"] == ", ".join(f["steps"]), f["episode_id"]


def test_simple_temporal_answers_are_the_next_or_previous_plan_step(rows):
    got = _each(rows, {"simple_just_after", "simple_just_before"})
    assert len(got) >= 2 * len(FACTS)
    for f, r in got:
        after = r["qtype"] == "simple_just_after"
        lead = "what did you do just after you " if after else "what did you do just before you "
        assert r["question"].startswith(lead) and r["question"].endswith("?"), r["question"]
        named = r["question"][len(lead):-1]
        assert f["steps"].count(named) == 1, (f["episode_id"], named)  # only a step done once is asked
        k = f["steps"].index(named) + (1 if after else -1)
        assert 0 <= k < len(f["steps"]) and r["answer"] == f["steps"][k], (f["episode_id"], r["question"])


def test_complex_temporal_answers_are_the_step_beside_the_one_described(rows):
    """The question quotes a human's description of step ``high_idx``; the answer is the plan step
    after or before it."""
    got = _each(rows, {"complex_just_after", "complex_just_before"})
    assert len(got) >= len(FACTS)
    for f, r in got:
        k = r["high_idx"] + (1 if r["qtype"] == "complex_just_after" else -1)
        assert 0 <= k < len(f["steps"]) and r["answer"] == f["steps"][k], (f["episode_id"], r["question"])


def test_did_you_is_yes_exactly_for_the_plan_steps(rows):
    got = _each(rows, {"simple_action_yes_no"})
    picks = Counter()
    for f, r in got:
        asked = r["question"][len("did you "):-1]
        assert r["answer"] == ("yes" if asked in f["steps"] else "no"), (f["episode_id"], r["question"])
        if asked.startswith("pick up the "):
            picks[r["answer"]] += 1
    assert len(got) >= 4 * len(FACTS) and picks["yes"] > 0 and picks["no"] > 0, picks


def test_an_action_either_or_answers_the_option_that_was_done(rows):
    got = _each(rows, {"simple_action_either_or"})
    assert len(got) >= len(FACTS)
    for f, r in got:
        done = [c for c in r["choices"] if c in f["steps"]]
        assert done == [r["answer"]], (f["episode_id"], r["question"], r["choices"])


def test_what_the_agent_acted_on_is_never_answered_unseen(rows):
    """An object the agent picked up, put something in or on, heated or cooled in, or switched had
    to be in view: a yes/no about it says yes, an either/or with it as one option answers it."""
    yes_no = [(f, r) for f, r in _each(rows, {"object_yes_no"}) if r["objects"][0] in f["interacted"]]
    either = [(f, r) for f, r in _each(rows, {"object_either_or"})
              if set(r["objects"]) & set(f["interacted"])]
    assert len(yes_no) >= 3 and len(either) >= 3, (len(yes_no), len(either))
    for f, r in yes_no:
        assert r["answer"] == "yes", (f["episode_id"], r["question"])
    for f, r in either:
        (i,) = [k for k, t in enumerate(r["objects"]) if t in f["interacted"]]
        assert r["answer"] == r["choices"][i], (f["episode_id"], r["question"])


def test_a_type_the_scene_lacks_is_never_answered_seen(rows):
    yes_no = [(f, r) for f, r in _each(rows, {"object_yes_no"}) if r["objects"][0] in f["absent"]]
    either = [(f, r) for f, r in _each(rows, {"object_either_or"}) if set(r["objects"]) & set(f["absent"])]
    assert yes_no and either, "none of the absent types is asked: the test would check nothing"
    for f, r in yes_no:
        assert r["answer"] == "no", (f["episode_id"], r["question"])
    for f, r in either:
        (i,) = [k for k, t in enumerate(r["objects"]) if t in f["absent"]]
        assert r["answer"] == r["choices"][1 - i], (f["episode_id"], r["question"])


def test_the_picked_up_objects_are_asked_about_as_picked_up(rows):
    """"did you pick up the X?" of a type the agent picked up says yes wherever it is asked (the
    type in words: its camel-case parts, lower-cased)."""
    def words(t: str) -> str:
        return re.sub(r"(?<=[a-z])(?=[A-Z])", " ", t).lower()

    asked = [(f, r) for f, r in _each(rows, {"simple_action_yes_no"})
             if r["question"] in {f"did you pick up the {words(t)}?" for t in f["picked_up"]}]
    assert len(asked) >= 3, len(asked)
    for f, r in asked:
        assert r["answer"] == "yes", (f["episode_id"], r["question"])


# -- the fixture against ALFRED's files ---------------------------------------------------------


def _raw_trajectories(path: Path, wanted: dict[str, str]) -> dict[str, dict]:
    """traj_data.json of each wanted task path, split -> task_path, from the archives or a tree."""
    import zstandard

    out = {}
    for split in sorted(set(wanted.values())):
        paths = {p for p, s in wanted.items() if s == split}
        tree = path / "data" / "json_2.1.0" / split
        if tree.is_dir():
            out.update({p: json.loads((tree / p / "traj_data.json").read_text()) for p in paths})
            continue
        dctx = zstandard.ZstdDecompressor(max_window_size=2**27)
        with open(path / f"json_2.1.0_{split}.tar.zst", "rb") as fh, dctx.stream_reader(fh) as r, \
                tarfile.open(fileobj=r, mode="r|") as tar:
            for m in tar:
                task = "/".join(m.name.split("/")[-3:-1])
                if m.name.endswith("/traj_data.json") and task in paths:
                    out[task] = json.loads(tar.extractfile(m).read())
    return out


@pytest.mark.alfred
def test_the_written_facts_are_alfreds(alfred):
    raw = _raw_trajectories(alfred.path, {f["task_path"]: f["split"] for f in FACTS})
    assert set(raw) == {f["task_path"] for f in FACTS}
    for f in FACTS:
        d = raw[f["task_path"]]
        assert d["task_id"] == f["episode_id"] and d["scene"]["floor_plan"] == f["scene"]
        plan = [h for h in d["plan"]["high_pddl"] if h["discrete_action"]["action"] != "NoOp"]
        actions = [[h["discrete_action"]["action"], h["discrete_action"]["args"]] for h in plan]
        assert actions == f["high_pddl"], f["episode_id"]

        def kind(i: str) -> str:
            return i.split("|")[0]

        acts = [(h["discrete_action"]["action"], h["planner_action"]) for h in plan]
        picked = {kind(p["objectId"]) for a, p in acts if a == "PickupObject"}
        put = {(kind(p["objectId"]), kind(p["receptacleObjectId"])) for a, p in acts if a == "PutObject"}
        acted = {kind(p[k]) for _, p in acts for k in ("objectId", "receptacleObjectId") if k in p}
        assert picked == set(f["picked_up"]) and put == {tuple(x) for x in f["put"]}, f["episode_id"]
        assert acted == set(f["interacted"]), f["episode_id"]
        in_scene = {p["objectName"].split("_")[0] for p in d["scene"]["object_poses"]}
        assert in_scene and not in_scene & set(f["absent"]), (f["episode_id"], in_scene & set(f["absent"]))
