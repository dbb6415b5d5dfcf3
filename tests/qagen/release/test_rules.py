"""The rules a release was built with, as data: a build writes them (``rules.json``), a release
made before takes them from the frozen table by generator version, and ``validate`` holds the
release to its own rules (per-type caps, columns), whichever generator made it."""

from __future__ import annotations

import shutil

import orjson
import pyarrow as pa
import pytest

from qagen.corpus.generate import GENERATOR_VERSION
from qagen.corpus.qtypes import DEFAULT_MAX_PER_TYPE, OWN_CAP
from qagen.corpus.rules import build_rules
from qagen.plumbing.errors import DataError
from qagen.plumbing.fileio import read_json, write_json
from qagen.plumbing.releases import RULES_FILE, RULES_TABLE, release_rules
from qagen.release.validate import _caps, validate

RULES = build_rules()


def test_the_caps_validate_holds_a_release_to():
    q = pa.chunked_array([["object_yes_no", "complex_just_before", "simple_action_yes_no", "ood_ordinary"]])
    assert _caps(q, {"max_per_type": 14}, RULES).to_pylist() == [OWN_CAP, 14, OWN_CAP, 14]
    assert _caps(q, {"max_per_type": 6}, RULES).to_pylist() == [6, 6, 6, 6]
    # rules without own caps (every release before generator 4.0) ask up to max_per_type of every type
    assert _caps(q, {"max_per_type": 14}, RULES | {"own_caps": {}}).to_pylist() == [14] * 4


def test_a_build_writes_its_rules_and_validates_by_them(built):
    replay, release = built
    manifest = orjson.loads((release / "manifest.json").read_bytes())
    assert manifest["max_per_type"] == DEFAULT_MAX_PER_TYPE
    assert read_json(release / RULES_FILE) == RULES == release_rules(release)
    report = validate(release, replay=replay)
    assert report.ok, report.text()


def test_the_table_holds_what_this_code_builds_for_its_generator():
    """The frozen table's entry for the generator at hand is what a build of it writes, so a
    release of it without ``rules.json`` (releases/v4) is held to the rules it was made with."""
    table = read_json(RULES_TABLE)["generators"]
    if GENERATOR_VERSION in table:
        assert table[GENERATOR_VERSION] == RULES
    for version, rules in table.items():
        # every generator in the table came before the annotations config (7.0): its rows hold every column
        assert set(rules) == set(RULES) - {"annotations"}, version
        assert set(rules["objects"]) == set(RULES["objects"]), version
        # every release before the episodes config: this code's columns but the evidence
        assert rules["columns"] == [c for c in RULES["columns"] if c != "evidence_states"], version


def test_a_release_without_rules_json_takes_the_tables(built, tmp_path):
    _, release = built
    copy = tmp_path / "r"
    shutil.copytree(release, copy)
    (copy / RULES_FILE).unlink()
    m = read_json(copy / "manifest.json")
    for version, own in (("3.0", {}), ("4.0", RULES["own_caps"])):
        write_json(copy / "manifest.json", m | {"generator_version": version})
        assert release_rules(copy)["own_caps"] == own
    # generator 3.0 had no own caps (a build of max_per_type 14 asks within them too) and no
    # evidence_states: the table's columns tell this build's shards from a 3.0 release's
    write_json(copy / "manifest.json", m | {"generator_version": "3.0"})
    report = validate(copy)
    assert not report.ok and any("the release's rules say" in p for p in report.problems), report.text()
    assert not any("over the cap" in p for p in report.problems)
    write_json(copy / "manifest.json", m | {"generator_version": "9.9"})
    with pytest.raises(DataError, match=r"rules\.json: missing.*no rules of generator '9\.9'"):
        release_rules(copy)
    report = validate(copy)
    assert not report.ok and "no rules of generator '9.9'" in report.text()


def test_validate_names_the_type_over_its_cap(built, tmp_path):
    _, release = built
    copy = tmp_path / "r"
    shutil.copytree(release, copy)
    m = orjson.loads((copy / "manifest.json").read_bytes())
    (copy / "manifest.json").write_bytes(orjson.dumps({**m, "max_per_type": 1}))
    report = validate(copy)
    assert not report.ok
    assert any("over the cap of " in p and "(max_per_type=1)" in p for p in report.problems), report.text()


def test_validate_reads_the_caps_and_columns_from_the_release(built, tmp_path):
    _, release = built
    copy = tmp_path / "r"
    shutil.copytree(release, copy)
    write_json(copy / RULES_FILE, RULES | {"own_caps": {"complex_just_before": 1}})
    report = validate(copy)
    assert any("over the cap of complex_just_before" in p for p in report.problems), report.text()
    write_json(copy / RULES_FILE, RULES | {"columns": RULES["columns"][:-1]})
    report = validate(copy)
    assert any("the release's rules say" in p for p in report.problems), report.text()
    write_json(copy / RULES_FILE, {"own_caps": {}, "columns": RULES["columns"]})
    report = validate(copy)
    assert not report.ok and "rules.json: objects: missing" in report.text()


def test_the_build_command_defaults_to_the_library_cap():
    import inspect

    from qagen.cli.build_cmd import build as build_cmd

    assert inspect.signature(build_cmd).parameters["max_per_type"].default.default == DEFAULT_MAX_PER_TYPE
