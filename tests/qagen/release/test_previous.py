"""qagen.release.previous and the card's "Changes since the previous release": previous.json
holds the older release's summary and the rows of it that the new replay's object states would
no longer ask (``qagen previous``), and the card's section is computed from those files."""

from __future__ import annotations

import dataclasses
import shutil

import orjson
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.corpus.visibility import load_visibility
from qagen.plumbing.fileio import read_json, write_json
from qagen.release import card, previous
from qagen.release.audit import audit
from qagen.release.stats import PAPER_TOTALS

from ...extras import need
from ..release_synth import write_release


def test_a_release_asks_nothing_its_own_replay_would_not(built):
    replay, release = built
    prev = previous.previous_rows(release, replay)
    manifest = orjson.loads((release / "manifest.json").read_bytes())
    assert prev["splits"] and all(prev["splits"].values())
    for split, by in prev["splits"].items():
        for q, c in by.items():
            assert c["rows"] == manifest["splits"][split]["counts"].get(q, 0), (split, q)
            assert c["no_longer_asked"] == c["yes_not_surely_seen"] == c["no_not_surely_unseen"] == 0


def test_rows_whose_state_changed_are_counted(built, monkeypatch):
    replay, release = built

    def blinded(path, split):  # the first episode of each split saw nothing, near everything
        vis = load_visibility(path, split)
        first = sorted(vis)[0]
        v = vis[first]
        vis[first] = dataclasses.replace(v, seen=frozenset(), near=v.scene | v.seen)
        return vis

    monkeypatch.setattr(previous, "load_visibility", blinded)
    prev = previous.previous_rows(release, replay)
    yes = sum(c["yes_not_surely_seen"] for by in prev["splits"].values() for c in by.values())
    total = sum(c["no_longer_asked"] for by in prev["splits"].values() for c in by.values())
    assert yes > 0 and total >= yes


def test_cli_writes_previous_json_into_the_new_release(built, tmp_path):
    replay, release = built
    new = tmp_path / "new"
    shutil.copytree(release, new)
    r = CliRunner().invoke(app, ["previous", str(new), "--previous", str(release), "--replay", str(replay)])
    assert r.exit_code == 0, r.output
    data = orjson.loads((new / previous.PREVIOUS_FILE).read_bytes())
    assert data["release"] == release.name and set(data["splits"]) == {"train", "valid_seen", "valid_unseen"}
    assert data["summary"] == previous.release_summary(release)
    assert f"Rows of `{release.name}` that this release's object states" in card.changes_section(new)


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    """Two audited synthetic releases, "old" and "new" (of other sizes), side by side."""
    need("audit")
    root = tmp_path_factory.mktemp("two")
    old = write_release(root / "old", {"train": 300, "valid_seen": 60, "valid_unseen": 60}, seed=1)
    new = write_release(root / "new", {"train": 320, "valid_seen": 70, "valid_unseen": 50}, seed=2)
    for r in (old, new):
        write_json(r / "audit.json", audit(r))
    return old, new


def test_the_changes_are_computed_from_the_two_releases_files(two, tmp_path):
    old, new = two[0], tmp_path / "new"
    shutil.copytree(two[1], new)
    rules = read_json(new / "rules.json")
    write_json(new / "rules.json", rules | {"own_caps": rules["own_caps"] | {"object_yes_no": 4}})
    write_json(new / previous.PREVIOUS_FILE, {"release": "old", "summary": previous.release_summary(old)})
    text = card.changes_section(new)
    assert text.startswith("## Changes since the previous release\n\nSince `old` (generator test)")
    was = read_json(old / "rules.json")["own_caps"]["object_yes_no"]
    assert f"- own cap of `object_yes_no`: {was} → 4" in text
    assert text.count("\n- ") == 1  # every other rule is the same
    m_old, m_new = read_json(old / "manifest.json"), read_json(new / "manifest.json")
    n_old, n_new = m_old["splits"]["valid_seen"]["rows"], m_new["splits"]["valid_seen"]["rows"]
    assert f"| valid_seen | {n_old:,} → {n_new:,} |" in text
    share = m_new["splits"]["train"]["rows"] - m_new["splits"]["train"]["counts"].get("short_summary", 0) \
        - m_new["splits"]["train"]["counts"].get("long_summary", 0)
    assert f"{share:,} ({share / PAPER_TOTALS['train']:.1%})" in text
    a_old, a_new = read_json(old / "audit.json"), read_json(new / "audit.json")

    def best(a, split):
        return a["qtypes"]["object_yes_no"]["splits"][split]["best"]

    assert (f"| `object_yes_no` | {best(a_old, 'valid_seen'):.3f} → {best(a_new, 'valid_seen'):.3f} "
            f"| {best(a_old, 'valid_unseen'):.3f} → {best(a_new, 'valid_unseen'):.3f} |") in text
    assert "no longer ask" not in text  # this previous.json counts no rows


def test_an_older_previous_json_reads_the_release_beside_it(two):
    old, new = two
    write_json(new / previous.PREVIOUS_FILE, {"release": "old", "splits": {}})
    assert previous.previous_summary(new) == previous.release_summary(old)
    write_json(new / previous.PREVIOUS_FILE, {"release": "gone", "splits": {}})
    assert previous.previous_summary(new) is None
    assert "`qagen previous` writes it" in card.changes_section(new)


def test_a_release_made_before_rules_json_compares_by_the_table(two, tmp_path):
    old, new = two
    v = tmp_path / "v"
    shutil.copytree(old, v)
    (v / "rules.json").unlink()
    write_json(v / "manifest.json", read_json(v / "manifest.json") | {"generator_version": "2.3"})
    s = previous.release_summary(v)
    assert s["rules"]["objects"]["yes_no_negative_share_pct"] == 45 and s["rules"]["own_caps"] == {}
    write_json(new / previous.PREVIOUS_FILE, {"release": "v", "summary": s})
    text = card.changes_section(new)
    assert "- object yes/no: most of an episode's candidate negatives asked (%): 45 → 35" in text
    assert "- object either/or: most of an episode's candidate negatives asked (%): none → 40" in text
