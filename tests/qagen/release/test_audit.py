"""qagen.release.audit: the text-only baselines, that they detect planted leaks, and the targets on
releases/v1."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.schema import EITHER_OR_QTYPES, YES_NO_QTYPES
from qagen.release import audit as audit_mod

from ...documented import AUDIT_TARGETS
from ...extras import need
from ..release_synth import RELEASE_V1, row, write_release, write_rows

need("audit")  # every test here runs the text baselines (scikit-learn)

BIG = {"train": 1000, "valid_seen": 400, "valid_unseen": 400}


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return audit_mod.audit(write_release(tmp_path_factory.mktemp("clean") / "r", BIG))


def _best(result, qtype, split):
    return result["qtypes"][qtype]["splits"][split]["best"]


def test_baselines_on_a_hand_made_release(tmp_path):
    q = "object_yes_no"
    train = [row("train", "t", q, k, "q1", a) for k, a in enumerate(["yes", "yes", "yes", "no"])]
    train += [row("train", "u", q, k, "q2", "no") for k in range(2)]
    e = "object_either_or"
    train += [row("train", "v", e, k, "x", a, choices=[a, "mug"]) for k, a in enumerate(["apple"] * 3)]
    train += [row("train", "w", e, 0, "x", "mug", choices=["apple", "mug"])]
    evals = [row("valid_seen", "a", q, 0, "q1", "yes"), row("valid_seen", "a", q, 1, "q2", "yes")]
    evals += [row("valid_seen", "a", q, 2, "q3", "no")]
    evals += [row("valid_seen", "b", e, 0, "y", "apple", choices=["mug", "apple"])]
    evals += [row("valid_seen", "b", e, 1, "z", "cup", choices=["pen", "cup"])]
    rel = write_rows(tmp_path / "r", {"train": train, "valid_seen": evals})
    r = audit_mod.audit(rel, eval_splits=["valid_seen"])
    yn = r["qtypes"][q]["splits"]["valid_seen"]["accuracy"]
    # Train answers: 3 yes / 3 no -> the tie goes to "no"; eval answers yes, yes, no.
    assert yn["answer_prior"] == pytest.approx(1 / 3, abs=1e-4)
    # q1 -> yes (3:1), q2 -> no, q3 unseen -> prior "no": right on q1 and q3.
    assert yn["question_majority"] == pytest.approx(2 / 3, abs=1e-4)
    assert yn["option_frequency"] is None
    eo = r["qtypes"][e]["splits"]["valid_seen"]["accuracy"]
    # "apple" is an answer 3 times, "mug" once: pick apple (right); pen/cup tie -> first option (wrong).
    assert eo["option_frequency"] == 0.5
    assert r["qtypes"][q]["chance"] == 0.5


def test_clean_corpus_stays_near_chance(clean):
    assert YES_NO_QTYPES and EITHER_OR_QTYPES
    for split in ("valid_seen", "valid_unseen"):
        for q in YES_NO_QTYPES:
            assert _best(clean, q, split) <= AUDIT_TARGETS["yes_no"], (q, split)
        for q in EITHER_OR_QTYPES:
            assert _best(clean, q, split) <= AUDIT_TARGETS["either_or"], (q, split)


def test_detects_negatives_drawn_from_rare_types(tmp_path, clean):
    r = audit_mod.audit(write_release(tmp_path / "r", BIG, leak=frozenset({"rare_negatives"})))
    for split in ("valid_seen", "valid_unseen"):
        acc = r["qtypes"]["object_yes_no"]["splits"][split]["accuracy"]
        assert acc["bow_logreg"] >= 0.85 > _best(clean, "object_yes_no", split) + 0.2
        assert not r["qtypes"]["object_yes_no"]["splits"][split]["meets_target"]
    assert not r["passed"]
    assert {m["qtype"] for m in r["missed"]} >= {"object_yes_no"}


def test_detects_option_order_that_tracks_the_answer(tmp_path):
    r = audit_mod.audit(write_release(tmp_path / "r", BIG, leak=frozenset({"option_order"})))
    assert EITHER_OR_QTYPES
    for q in EITHER_OR_QTYPES:
        for split in ("valid_seen", "valid_unseen"):
            s = r["qtypes"][q]["splits"][split]
            assert s["accuracy"]["bow_logreg"] >= 0.95 and s["meets_target"] is False
            # The answer-frequency baseline alone does not see the order; the position classifier does.
            assert s["accuracy"]["option_frequency"] < 0.65


def test_detects_a_template_that_gives_the_answer_away(tmp_path):
    r = audit_mod.audit(write_release(tmp_path / "r", BIG, leak=frozenset({"template"})))
    for split in ("valid_seen", "valid_unseen"):
        assert r["qtypes"]["object_yes_no"]["splits"][split]["accuracy"]["bow_logreg"] >= 0.95


def test_audit_is_deterministic_and_markdown_lists_every_cell(tmp_path):
    rel = write_release(tmp_path / "r")
    a, b = audit_mod.audit(rel), audit_mod.audit(rel)
    assert a == b
    md = audit_mod.audit_markdown(a)
    text_table = md.split("\n\nContext baselines")[0]
    rows = [ln for ln in text_table.splitlines() if ln.startswith("| object_yes_no |")]
    assert [ln.split(" | ")[1] for ln in rows] == ["valid_seen", "valid_unseen"]
    # The sorted-key JSON round trip gives the same table.
    assert audit_mod.audit_markdown(json.loads(json.dumps(a, sort_keys=True))) == md


def test_known_limit_is_printed_and_accepted(tmp_path, monkeypatch):
    rel = write_release(tmp_path / "r", leak=frozenset({"rare_negatives"}))
    monkeypatch.setattr(audit_mod, "KNOWN_LIMITS", {"object_yes_no": "because of X"})
    r = audit_mod.audit(rel)
    missed = {m["qtype"] for m in r["missed"]}
    assert "object_yes_no" in missed
    assert r["passed"] == missed.issubset({"object_yes_no"})
    assert "`object_yes_no`: because of X" in audit_mod.audit_markdown(r)


def test_command_json_write_card_and_check(tmp_path):
    rel = write_release(tmp_path / "r", leak=frozenset({"option_order"}))
    runner = CliRunner()
    res = runner.invoke(app, ["audit", str(rel), "--json"])
    # the planted option order beats a text target that must hold: the JSON is printed, the exit is 1
    assert res.exit_code == 1, res.output
    out = json.loads(res.stdout)
    assert out["qtypes"]["object_either_or"]["splits"]["valid_seen"]["best"] >= 0.95
    assert not out["verdicts_passed"]
    assert any(v["panel"] == "text" and v["qtype"] == "object_either_or" and not v["ok"]
               for v in out["verdicts"])
    assert not (rel / "audit.json").exists()  # a plain audit leaves the release untouched
    res = runner.invoke(app, ["audit", str(rel), "--write-card", "--check"])
    assert res.exit_code == 1
    assert json.loads((rel / "audit.json").read_text())["passed"] is False
    assert "| object_either_or | valid_seen |" in (rel / "README.md").read_text()


def test_missing_split_is_a_clean_error(tmp_path):
    rel = write_rows(tmp_path / "r", {"train": [row("train", "e", "object_yes_no", 0, "q", "no")]})
    res = CliRunner().invoke(app, ["audit", str(rel)])
    assert res.exit_code == 1 and "valid_seen" in res.output and "Traceback" not in res.output


@pytest.mark.slow
@pytest.mark.skipif(not (RELEASE_V1 / "manifest.json").exists(), reason="releases/v1 not built yet")
def test_committed_release_meets_the_targets():
    r = audit_mod.audit(RELEASE_V1)
    for q, e in r["qtypes"].items():
        if e["target"] is None:
            continue
        for split in ("valid_seen", "valid_unseen"):
            s = e["splits"][split]
            assert s["best"] <= e["target"] or q in audit_mod.KNOWN_LIMITS, (q, split, s)
    assert set(r["qtypes"]) >= set(YES_NO_QTYPES + EITHER_OR_QTYPES)
    card = (RELEASE_V1 / "README.md").read_text()
    assert "## Leakage audit" in card and "| object_yes_no | valid_seen |" in card
    for q in audit_mod.KNOWN_LIMITS:
        assert audit_mod.KNOWN_LIMITS[q] in card
