"""validate's evidence check reads each type's rule from its record, whatever its category and
whenever it was registered: a registered type's wrong evidence fails, a type without a rule too."""

from __future__ import annotations

import pyarrow as pa
import pytest

from qagen.plumbing import qtypes
from qagen.plumbing.qtypes import QTypeSpec
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA
from qagen.release.episodes_check import check_evidence
from qagen.release.validate import Report

# one episode of five states: plan step 0 at states 0-1, step 1 at 2-3, the final state step 1's;
# a mug surely seen at states 1 and 2
_STEPS = [0, 0, 1, 1, 1]
_SEEN = [[], ["Mug"], ["Mug"], [], []]


def _episodes() -> pa.Table:
    n = len(_STEPS)
    return pa.Table.from_pydict({
        "split": ["train"] * n, "episode_id": ["e1"] * n, "state_idx": list(range(n)), "high_idx": _STEPS,
        "action": ["MoveAhead"] * (n - 1) + ["End"], "action_targets": [[]] * n, "x": [0.0] * n,
        "y": [0.0] * n, "z": [0.0] * n, "rotation": [0.0] * n, "horizon": [0.0] * n, "seen_types": _SEEN,
        "seen_object_ids": [[]] * n, "uncertain_types": [[]] * n, "frame": [None] * n,
    }, schema=EPISODE_ARROW_SCHEMA)


def _problems(qtype: str, evidence: list[int], *, answer="yes", objects=("Mug",), high_idx=1) -> list[str]:
    row = {"question_id": f"e1/{qtype}/00", "split": "train", "episode_id": "e1", "qtype": qtype,
           "answer": answer, "objects": list(objects), "high_idx": high_idx, "evidence_states": evidence}
    report = Report("r")
    assert check_evidence(pa.Table.from_pylist([row]), _episodes(), report) == 1
    return report.problems


@pytest.fixture
def toy():
    """A registered action type whose category ("object") does not say its rule ("named_step")."""
    s = QTypeSpec("toy_opened_yes_no", "object", "yes_no", objects=1, evidence="named_step")
    qtypes.add_spec(s)
    yield s.name
    qtypes.remove_spec(s.name)


def test_a_registered_type_is_held_to_its_records_rule(toy):
    assert _problems(toy, [2, 3, 4]) == []  # every state of plan step 1
    # the states where the mug is seen would pass the rule of its category, not its own
    (p,) = _problems(toy, [1, 2])
    assert "not the states of plan step 1" in p
    (p,) = _problems(toy, [2, 3])  # a state of the step left out
    assert "not the states of plan step 1" in p
    assert "sure absence" in _problems(toy, [2], answer="no")[0]


def test_a_type_whose_record_names_no_rule_fails_rather_than_passes():
    s = QTypeSpec("toy_no_rule_yes_no", "action", "yes_no")
    qtypes.add_spec(s)
    try:
        (p,) = _problems(s.name, [2, 3, 4])
        assert "names no evidence rule" in p
    finally:
        qtypes.remove_spec(s.name)


@pytest.mark.parametrize(("qtype", "good", "bad"), [
    ("object_yes_no", [1, 2], [1]),
    ("simple_action_yes_no", [2, 3, 4], [0, 1]),
    ("simple_just_before", [0, 1], [2, 3, 4]),  # names step 1; just before it is step 0
    ("simple_just_after", None, [0, 1]),  # nothing after step 1: any evidence is wrong
    ("long_summary", [0, 1, 2, 3, 4], [0, 1, 2, 3]),
])
def test_the_shipped_rules(qtype, good, bad):
    if good is not None:
        assert _problems(qtype, good) == []
    assert len(_problems(qtype, bad)) == 1


def test_the_extended_rules():
    from qagen.corpus.extended import known

    with known():
        assert _problems("seen_by", [1]) == []  # seen before step 1 begins (state 2)
        assert len(_problems("seen_by", [1, 2])) == 1
        assert _problems("take_out", [2]) == []  # step 1's states where the mug is seen
        assert len(_problems("take_out", [2, 3])) == 1
        assert _problems("order_yes_no", [0, 1, 2, 3, 4]) == []  # every state of two steps
        assert len(_problems("order_yes_no", [0, 1, 2])) == 1


def test_the_report_is_the_same_on_any_number_of_workers(built, monkeypatch):
    """The rows are checked in chunks on the workers; their problems come back in row order."""
    import pyarrow.parquet as pq

    from qagen.plumbing.fileio import read_json
    from qagen.release import episodes_check

    from ..shard_edit import split_table

    _, release = built
    m = read_json(release / "manifest.json")
    episodes = pa.concat_tables([pq.read_table(release / e["path"]) for e in m["episode_shards"]])
    splits = ("train", "valid_seen", "valid_unseen")
    rows = pa.concat_tables([split_table(release, s) for s in splits]).to_pylist()
    for r in rows[3::300]:  # a wrong evidence every 300 rows, a missing episode once
        r["evidence_states"] = [*r["evidence_states"], 10_000]
    rows[5]["episode_id"] = "nowhere"
    table = pa.Table.from_pylist(rows)
    got = []
    for workers, chunk in ((1, episodes_check.CHUNK), (2, 7), (3, 50)):
        monkeypatch.setattr(episodes_check, "CHUNK", chunk)
        report = Report("r")
        n = check_evidence(table, episodes, report, workers=workers)
        got.append((n, report.problems))
    assert got[0] == got[1] == got[2]
    n, problems = got[0]
    assert n == len(rows) - 1 and len(problems) == len(rows[3::300]) + 1 > 5
    assert any("nowhere" not in p and "not ascending states" in p for p in problems)
    assert any(p.startswith(f"{rows[5]['question_id']}: its episode has no rows") for p in problems)


def _row_by_row(episodes: pa.Table) -> tuple[list[str], dict]:
    """What reading the rows one by one says: the first row out of place, else each episode's
    plan steps and the states where each type is seen."""
    report, out, prev = Report("r"), {}, None
    cols = episodes.select(["split", "episode_id", "state_idx", "high_idx", "seen_types"]).to_pydict()
    for split, eid, k, h, seen in zip(*cols.values(), strict=True):
        if prev is not None and prev[0] == split and (eid, k) <= prev[1:]:
            report.add(f"episodes/{split}: rows not in (episode_id, state_idx) order at {eid} state {k}")
            return report.problems, {}
        prev = (split, eid, k)
        steps, seen_at = out.setdefault((split, eid), ([], {}))
        if k != len(steps):
            report.add(f"episodes/{split}: episode {eid}: state {k} where state {len(steps)} was due")
            return report.problems, {}
        steps.append(h)
        for t in seen:
            seen_at.setdefault(t, set()).add(k)
    return report.problems, out


def _tampered(rows: list[dict], how: str, rng) -> list[dict]:
    rows = [dict(r) for r in rows]
    i = int(rng.integers(1, len(rows) - 1))
    if how == "swap":
        rows[i], rows[i + 1] = rows[i + 1], rows[i]
    elif how == "drop":
        del rows[i]
    elif how == "repeat":
        rows.insert(i, dict(rows[i]))
    elif how == "renumber":
        rows[i]["state_idx"] += int(rng.choice([-2, -1, 1, 3]))
    elif how == "episode moved":  # one episode's rows before the episode before it
        eids = sorted({r["episode_id"] for r in rows if r["split"] == rows[i]["split"]})
        if len(eids) > 1:
            e = eids[int(rng.integers(1, len(eids)))]
            mine = [r for r in rows if r["episode_id"] == e]
            rest = [r for r in rows if r["episode_id"] != e]
            at = next(j for j, r in enumerate(rest) if r["split"] == mine[0]["split"])
            rows = rest[:at] + mine + rest[at:]
    elif how == "split recurs":  # a split's last episode after the next split's rows, as it is or renumbered
        first = rows[0]["split"]
        last_e = [r for r in rows if r["split"] == first][-1]["episode_id"]
        mine = [r for r in rows if r["episode_id"] == last_e]
        rest = [r for r in rows if r["episode_id"] != last_e]
        half = len(mine) // 2
        rows = ([r for r in rest if r["split"] == first] + mine[:half]
                + [r for r in rest if r["split"] != first] + mine[half:])
    return rows


TAMPERINGS = ["none", "swap", "drop", "repeat", "renumber", "episode moved", "split recurs"]


@pytest.mark.parametrize("how", TAMPERINGS)
def test_the_episode_spans_say_what_reading_row_by_row_says(built, how):
    """The order check on integer arrays reports the first row out of place as a row-by-row
    reading does, and the index it gives each chunk's rows is the same, on many tamperings."""
    import numpy as np
    import pyarrow.parquet as pq

    from qagen.plumbing.fileio import read_json
    from qagen.release.episodes_check import _episode_index, _episode_spans

    _, release = built
    m = read_json(release / "manifest.json")
    rows = pa.concat_tables([pq.read_table(release / e["path"]) for e in m["episode_shards"]]).to_pylist()
    rng = np.random.default_rng(len(how))
    for _ in range(25 if how != "none" else 1):
        edited = _tampered(rows, how, rng) if how != "none" else rows
        t = pa.Table.from_pylist(edited, schema=EPISODE_ARROW_SCHEMA)
        want_problems, want_index = _row_by_row(t)
        report = Report("r")
        spans = _episode_spans(t, report)
        assert report.problems == want_problems
        assert bool(spans) == bool(want_index)
        assert _episode_index(t, spans, sorted(spans)) == want_index
    if how in ("none", "split recurs"):
        assert want_index and not want_problems  # a split that recurs goes on counting its episode's states
    elif how in ("swap", "repeat", "renumber", "episode moved"):
        assert want_problems
