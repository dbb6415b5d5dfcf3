"""evidence_states: each row names the replay states that support its answer, and
``validate --replay`` holds every row to them."""

from __future__ import annotations

import shutil

import pyarrow.parquet as pq
import pytest

from qagen.corpus.qtypes import TABLE
from qagen.corpus.visibility import load_episode_states, load_visibility
from qagen.release.validate import validate

from ..shard_edit import reseal, split_table, write_rows
from .test_build import _fix_checksum, _tamper_rows


def _rows(release, split):
    return split_table(release, split).to_pylist()


@pytest.mark.parametrize("split", ["train", "valid_seen", "valid_unseen"])
def test_every_rows_evidence_is_what_its_answer_rests_on(release, replay, split):
    states = load_episode_states(replay, split)
    vis = load_visibility(replay, split)
    table = pq.read_table(replay / "states" / f"{split}.parquet").to_pylist()
    visible = {(s["episode_id"], s["state_idx"]): set(s["visible_types"]) for s in table}
    step = {(s["episode_id"], s["state_idx"]): s["high_idx"] for s in table}
    kinds = set()
    for r in _rows(release, split):
        ev, eid, cat = r["evidence_states"], r["episode_id"], TABLE[r["qtype"]].category
        assert ev == sorted(set(ev)), r["question_id"]
        if r["answer"] == "no":  # a sure absence: nothing supports it
            assert ev == [], r["question_id"]
            kinds.add("absence")
            continue
        assert ev, r["question_id"]
        if cat == "object":
            (t,) = [o for o in r["objects"] if o in vis[eid].seen]
            # exactly the states where the type is surely seen
            n = len(states[eid].high_idx)
            assert ev == [k for k in range(n) if t in visible[eid, k]], r["question_id"]
        elif cat == "action":
            assert {step[eid, k] for k in ev} == {r["high_idx"]}, r["question_id"]
            assert ev == [k for k in range(len(states[eid].high_idx)) if step[eid, k] == r["high_idx"]]
        elif cat == "temporal":
            (h,) = {step[eid, k] for k in ev}  # one step, and not the one the question names
            before = r["qtype"].endswith("before")
            assert h != r["high_idx"] and (h < r["high_idx"]) == before, r["question_id"]
        elif cat == "summary":
            assert ev == list(range(len(states[eid].high_idx)))
        kinds.add(cat)
    assert kinds == {"absence", "object", "action", "temporal", "summary"}


def test_ood_rows_have_no_evidence(release):
    assert {tuple(r["evidence_states"]) for r in _rows(release, "ood")} == {()}


@pytest.mark.parametrize("corrupt", ["yes_moved", "no_given_states", "action_step", "out_of_range"])
def test_validate_replay_rejects_a_corrupted_evidence_row(release, replay, tmp_path, corrupt):
    root = tmp_path / "copy"
    shutil.copytree(release, root)

    def tamper(rows):
        if corrupt == "yes_moved":  # a "yes" pointing at a state where its object is not in view
            r = next(r for r in rows if r["qtype"] == "object_yes_no" and r["answer"] == "yes"
                     and 0 not in r["evidence_states"])
            r["evidence_states"] = [0] + r["evidence_states"]
        elif corrupt == "no_given_states":
            r = next(r for r in rows if r["qtype"] == "object_yes_no" and r["answer"] == "no")
            r["evidence_states"] = [1]
        elif corrupt == "action_step":
            r = next(r for r in rows if r["qtype"] == "simple_action_yes_no" and r["answer"] == "yes")
            r["evidence_states"] = r["evidence_states"][:-1] + [r["evidence_states"][-1] + 1]
        else:
            r = next(r for r in rows if r["qtype"] == "long_summary")
            r["evidence_states"] = r["evidence_states"] + [10_000]

    p = _tamper_rows(root, tamper)  # valid_seen
    _fix_checksum(root, p)
    # the release's own episode rows tell, and so does the replay
    for report in (validate(root), validate(root, replay=replay)):
        assert not report.ok and any("evidence" in x for x in report.problems), report.text()
    assert "rederived_rows" not in validate(root, replay=replay).checked  # the core check stops first


def test_validate_replay_checks_evidence_against_the_replay_itself(release, replay, tmp_path):
    """Episode rows and evidence moved together (each consistent with the other) pass the core
    checks; the replay still tells."""
    import pyarrow as pa

    from qagen.plumbing.fileio import write_parquet

    root = tmp_path / "copy"
    shutil.copytree(release, root)
    p = root / "episodes/valid_seen/part-00000.parquet"
    ep = pq.read_table(p).to_pylist()
    rows = _rows(root, "valid_seen")
    r, t, k = next((r, r["objects"][0], s["state_idx"]) for r in rows for s in ep
                   if r["qtype"] == "object_yes_no" and r["answer"] == "yes"
                   and s["episode_id"] == r["episode_id"] and r["objects"][0] not in s["seen_types"])
    for s in ep:  # the type now "seen" at state k too, in the release's episode rows
        if s["episode_id"] == r["episode_id"] and s["state_idx"] == k:
            s["seen_types"] = sorted(s["seen_types"] + [t])
    for q in rows:  # and every row about it points there
        if q["episode_id"] == r["episode_id"] and t in q["objects"] and q["answer"] != "no":
            q["evidence_states"] = sorted(q["evidence_states"] + [k])
    write_parquet(p, pa.Table.from_pylist(ep, schema=pq.read_schema(p).remove_metadata()))
    write_rows(root, rows)
    reseal(root)
    assert validate(root).ok
    report = validate(root, replay=replay)
    assert not report.ok and any(f"{t} is not surely seen there" in x for x in report.problems), report.text()
