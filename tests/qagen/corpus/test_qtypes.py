"""The question-type table: a generator for every record, a new type is one module and one record
(build, validate, audit, stats and the card take it as they take the shipped ones), and the base
says why a type asked nothing."""

from __future__ import annotations

import dataclasses
import pickle
from collections import Counter

import orjson
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.corpus import buildgen, qtypes
from qagen.corpus.build import build
from qagen.corpus.generate import GENERATOR_VERSION
from qagen.corpus.priors import Priors
from qagen.corpus.qtypes import TABLE, answers_of, registered
from qagen.plumbing import qtypes as plumbing_qtypes
from qagen.plumbing.errors import DataError
from qagen.plumbing.fileio import write_json
from qagen.plumbing.qtypes import SPECS, QTypeSpec, names
from qagen.plumbing.schema import (
    CATEGORY,
    EITHER_OR_QTYPES,
    QUESTION_QTYPES,
    SUMMARY_QTYPES,
    TEMPORAL_QTYPES,
    YES_NO_QTYPES,
)
from qagen.release import card, stats
from qagen.release.audit import AuditError, audit, audit_markdown
from qagen.release.rederive import rederive
from qagen.release.validate import Report, validate

from ...documented import AUDIT_TARGETS
from ..qa_synth import write_replay
from ..shard_edit import edit_rows, reseal, split_table
from . import toy_qtype as toy
from .toy_qtype import PREFIX

TOY = toy.RECORD.name  # the toy type's name, as its record writes it


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    # episodes that open fridges, cabinets, drawers and microwaves, for the toy type to ask about
    return write_replay(tmp_path_factory.mktemp("replay"), opens=True)


def test_table_attaches_a_generator_to_every_record():
    assert tuple(TABLE) == names(ood=False) == QUESTION_QTYPES + SUMMARY_QTYPES
    assert all(t.spec is SPECS[q] for q, t in TABLE.items())
    # the contract's tuples are read from the same records
    assert {q: s.category for q, s in SPECS.items()} == CATEGORY
    assert tuple(q for q, t in TABLE.items() if t.answers == "yes_no") == YES_NO_QTYPES
    assert tuple(q for q, t in TABLE.items() if t.answers == "either_or") == EITHER_OR_QTYPES
    assert tuple(q for q, t in TABLE.items() if t.answers == "step") == TEMPORAL_QTYPES


def test_a_record_without_a_generator_is_an_error_not_a_type_skipped(monkeypatch):
    orphan = QTypeSpec("orphan_yes_no", "action", "yes_no")
    monkeypatch.setitem(plumbing_qtypes.SPECS, orphan.name, orphan)
    with pytest.raises(RuntimeError, match=r"no generator for \['orphan_yes_no'\]"):
        qtypes._check_table()
    with pytest.raises(KeyError, match="'orphan' has no record"):
        answers_of("orphan")


# -- a type that does not ship: one module (toy_qtype.py) and its record ---------------------

@pytest.fixture
def toy_release(replay, tmp_path):
    """A build of the synthetic replay with the toy type registered (for the test's duration)."""
    with registered(toy.RECORD):
        m = build(replay, tmp_path / "r", alfred=False, progress=False)
        yield tmp_path / "r", m
    assert TOY not in TABLE and TOY not in SPECS


def test_a_new_type_is_one_module_and_one_record(replay, toy_release):
    out, m = toy_release
    q = TOY
    # asked after the shipped question types, before the summary prompts (its record's kind)
    questions = list(QUESTION_QTYPES) + [q]
    assert list(TABLE) == questions + list(SUMMARY_QTYPES)
    assert list(SPECS) == questions + list(SUMMARY_QTYPES) + list(names(ood=True))
    train = m["splits"]["train"]
    assert train["counts"][q] > 0
    assert train["balance"][q]["yes"] == train["balance"][q]["no"] > 0
    assert train["skipped"][q]["nothing opened"] > 0  # the episodes that opened nothing say so

    # validate: its rows held to its record's rules (category, yes/no, its own cap) and their
    # answers re-derived by its own check
    report = validate(out, replay=replay)
    assert report.ok, report.text()
    table = split_table(out, "train")
    rows = table.filter(pc.equal(table.column("qtype"), q))
    assert set(rows.column("category").to_pylist()) == {"action"}
    assert report.checked["rederived_rows"] >= table.num_rows
    answers, ids = rows.column("answer").to_pylist(), rows.column("question_id").to_pylist()
    flip = {ids[answers.index(a)]: b for a, b in (("no", "yes"), ("yes", "no"))}  # one row each way
    flipped = [r | {"answer": flip.get(r["question_id"], r["answer"])} for r in table.to_pylist()]
    bad = Report(str(out))
    rederive(pa.Table.from_pylist(flipped, schema=table.schema), m, bad, replay=replay,
             priors=Priors.load(out / "priors.json"))
    for qid, wrong in flip.items():
        right = "no" if wrong == "yes" else "yes"
        assert any(qid in p and f"answer should be {right!r}" in p for p in bad.problems), bad.problems

    # audit: its baselines and target are those of a yes/no type
    result = audit(out)
    assert result["qtypes"][q]["kind"] == "yes_no"
    assert result["qtypes"][q]["target"] == AUDIT_TARGETS["yes_no"]
    assert set(result["qtypes"][q]["splits"]) == {"valid_seen", "valid_unseen"}
    assert f"| {q} | valid_seen |" in audit_markdown(result)
    write_json(out / "audit.json", result)

    # stats: counted from its rows, after the shipped types, among the question types
    table_counts, md = stats.write_stats(out)
    assert list(table_counts["train"]) == questions + list(SUMMARY_QTYPES)
    assert table_counts["train"][q] == train["counts"][q]
    assert f"| {q} | {train['counts'][q]:,} |" in md
    assert stats.yes_no_balance(out)["valid_seen"][q] == 0.5
    assert stats.question_total(table_counts["train"]) == sum(
        n for t, n in table_counts["train"].items() if t not in SUMMARY_QTYPES)

    # card: an example row, its counts, its balance and its audit rows
    text = card.write_card(out).read_text()
    assert f"| `{q}` | {PREFIX}" in text
    assert text.count(f"| {q} |") >= 4  # counts, yes/no balance, audit (two splits)
    assert "| ten question types |" in text  # the nine and the toy, as the row sums them
    assert "short and long summaries" in text and f"`{q}`" in text.split("One example row")[0]

    # prompts --rule: every row of the type answered by the rule its record names, which reads the
    # episode text's "open <type>" actions and so answers each right; score: the predictions
    # scored, the type's rows among them
    prompts = out.parent / "valid_seen.jsonl"
    run = CliRunner().invoke(app, ["prompts", "--release", str(out), "--split", "valid_seen", "--out",
                                   str(prompts), "--rule", "--no-ood"])
    assert run.exit_code == 0, run.output
    preds = [orjson.loads(line) for line in prompts.with_name("valid_seen.predictions.jsonl").read_bytes()
             .splitlines()]
    mine = [p for p in preds if f"/{q}/" in p["question_id"]]
    assert len(mine) == m["splits"]["valid_seen"]["counts"][q] > 0
    valid = split_table(out, "valid_seen").to_pylist()
    gold = {r["question_id"]: r["answer"] for r in valid if r["qtype"] == q}
    assert {p["question_id"]: p["prediction"] for p in mine} == gold and set(gold.values()) == {"yes", "no"}
    run = CliRunner().invoke(app, ["score", str(prompts.with_name("valid_seen.predictions.jsonl")),
                                   "--release", str(out), "--json"])
    assert run.exit_code == 0, run.output
    assert q in run.stdout


def test_a_new_types_wrong_evidence_fails_validate(toy_release):
    out, _ = toy_release
    q = TOY

    def shift(rows):  # a "yes" of the toy type (the step that opened it): its states moved back by one
        r = next(r for r in rows if r["qtype"] == q and r["answer"] == "yes")
        r["evidence_states"] = [k - 1 for k in r["evidence_states"]]
        return r["question_id"]

    qid = edit_rows(out, shift)
    reseal(out)
    report = validate(out)
    assert not report.ok
    assert [p for p in report.problems if qid in p] == [
        f"{qid}: evidence_states are not the states of plan step {_high_idx(out, qid)}"]


def _high_idx(out, qid) -> int:
    t = split_table(out, "valid_seen")
    return t.filter(pc.equal(t.column("question_id"), qid)).column("high_idx")[0].as_py()


def test_rows_of_a_type_without_a_record_are_errors(toy_release):
    out, _ = toy_release
    qtypes.unregister(TOY)  # the release stays, its type's record goes
    try:
        report = validate(out)
        assert not report.ok
        assert any(f"counts: '{TOY}' is not one of" in p for p in report.problems)
        with pytest.raises(AuditError, match=f"'{TOY}' has no record"):
            audit(out)
        # stats still counts every row, the unknown type listed after the known ones
        assert list(stats.counts(out)["train"])[-1] == TOY
        # the card cannot word a type without a record: it refuses, in one line, not leaves it out
        with pytest.raises(DataError, match=rf"rows of question type\(s\) {TOY} without a record"):
            card.write_card(out)
    finally:
        qtypes.register(toy.RECORD)  # for the fixture's own unregistering


def test_a_worker_that_did_not_fork_registers_the_parents_types():
    with registered(toy.RECORD):
        work = pickle.loads(pickle.dumps({"qtypes": tuple(TABLE.values())}))  # as a spawned worker gets it
    assert TOY not in TABLE  # that worker imported qagen afresh: no toy type
    try:
        buildgen._init(work)
        assert TABLE[TOY] == toy.RECORD and SPECS[TOY] == toy.RECORD.spec
        assert list(TABLE)[:-1] == list(names(ood=False))[:-1]  # the shipped ones as they were
    finally:
        buildgen._init({})
        qtypes.unregister(TOY)


# -- why a type asked nothing ---------------------------------------------------------------

def test_every_episode_has_questions_of_a_type_or_a_reason(replay, tmp_path):
    m = build(replay, tmp_path / "s", alfred=False, progress=False, max_per_type=1, skip_counts=True)
    assert validate(tmp_path / "s").ok  # the counts fit the manifest schema
    for split in ("train", "valid_seen", "valid_unseen"):
        t = split_table(tmp_path / "s", split).to_pylist()
        with_rows = Counter(q for q, _ in {(r["qtype"], r["episode_id"]) for r in t})
        summary = m["splits"][split]
        assert summary["skipped"], split  # a cap of 1 leaves no yes/no type a question
        for q in TABLE:
            skipped = sum(summary["skipped"].get(q, {}).values())
            assert with_rows[q] + skipped == summary["episodes"], (split, q)


def test_reasons_name_the_cause(replay, tmp_path):
    m = build(replay, tmp_path / "one", alfred=False, progress=False, max_per_type=1, skip_counts=True)
    reasons = m["splits"]["train"]["skipped"]
    # a cap of one leaves no room for a yes/no pair: every yes/no type says so for every episode
    assert reasons["object_yes_no"] == {"cap below one pair": m["splits"]["train"]["episodes"]}
    assert "cap below one pair" in reasons["simple_action_yes_no"]


def test_manifests_after_v1_carry_the_counts_v1_manifests_did_not(replay, tmp_path):
    assert not GENERATOR_VERSION.startswith("1.")  # v1 (1.0) manifests stay as they were, without them
    m = build(replay, tmp_path / "v2", alfred=False, progress=False)
    assert "skipped" in orjson.loads((tmp_path / "v2" / "manifest.json").read_bytes())["splits"]["train"]
    assert "skipped" in m["splits"]["valid_seen"]
    m = build(replay, tmp_path / "v1", alfred=False, progress=False, skip_counts=False)
    assert all("skipped" not in s for s in m["splits"].values())


def test_a_registered_type_leaves_the_shipped_types_rows_as_they_were(replay, toy_release, tmp_path):
    out, _ = toy_release
    qtypes.unregister(TOY)
    try:
        build(replay, tmp_path / "plain", alfred=False, progress=False)
    finally:
        qtypes.register(toy.RECORD)  # for the fixture's own unregistering
    for split in ("train", "valid_seen", "valid_unseen"):
        with_toy = split_table(out, split).to_pylist()
        without = split_table(tmp_path / "plain", split).to_pylist()
        shipped = [r for r in with_toy if r["qtype"] != TOY]
        assert len(shipped) < len(with_toy) and shipped == without, split


def test_category_reads_the_records_a_type_registered_later_included():
    assert TOY not in CATEGORY
    with registered(toy.RECORD):
        assert CATEGORY[TOY] == "action" and len(CATEGORY) == len(SPECS)
    assert TOY not in CATEGORY and dict(CATEGORY) == {q: s.category for q, s in SPECS.items()}


def test_a_type_that_writes_evidence_without_a_rule_is_refused():
    no_rule = dataclasses.replace(toy.RECORD, spec=dataclasses.replace(toy.RECORD.spec, evidence=None))
    with pytest.raises(ValueError, match="names no rule"):
        qtypes.register(no_rule)
    assert TOY not in TABLE and TOY not in SPECS
