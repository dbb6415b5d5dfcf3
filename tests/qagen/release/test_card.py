"""qagen.release.card: the dataset card's front matter, sections, data-derived tables and stability."""

from __future__ import annotations

import shutil

import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.fileio import read_json, write_json
from qagen.plumbing.schema import QA_COLUMNS
from qagen.release import card, card_tables, holdout, stats
from qagen.release.audit import audit

from ...extras import need
from ..release_synth import row, write_release, write_rows


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    need("stats", "audit")  # the card shows counts.png and audit.json, which they make
    rel = write_release(tmp_path_factory.mktemp("c") / "r")
    stats.write_stats(rel, out=rel)  # as make release does
    holdout.write_holdout(rel)
    write_json(rel / "audit.json", audit(rel))
    card.write_card(rel)
    return rel


def _front(text: str) -> dict:
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n", 2)[1])


def _section(text: str, title: str) -> str:
    return text.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def test_front_matter_is_hugging_face_form(release):
    meta = _front((release / "README.md").read_text())
    assert meta["license"] == "mit"
    assert set(meta["task_categories"]) == {"question-answering", "summarization"}
    assert meta["pretty_name"]
    (cfg,) = meta["configs"]
    files = {d["split"]: d["path"] for d in cfg["data_files"]}
    assert files == {s: f"{s}/*.parquet" for s in ("train", "valid_seen", "valid_unseen", "ood")}
    for split, glob in files.items():
        assert sorted(release.glob(glob)) == stats.shard_paths(release, split)
    # the release's own columns (this one predates evidence_states)
    shard = stats.shard_paths(release, "train")[0]
    assert [f["name"] for f in meta["dataset_info"]["features"]] == pq.read_schema(shard).names
    assert pq.read_schema(shard).names == [c for c in QA_COLUMNS if c != "evidence_states"]


def test_one_example_row_per_qtype_taken_from_the_data(release):
    text = (release / "README.md").read_text()
    present = {q for c in stats.counts(release).values() for q in c}
    rows = [ln for ln in _section(text, "Schema").splitlines() if ln.startswith("| `")]
    examples = {
        ln.split(" | ")[0].strip("| `"): ln for ln in rows if ln.split(" | ")[0].strip("| `") in present
    }
    assert set(examples) == present
    data = [r for p in sorted(release.glob("*/*.parquet")) for r in pq.read_table(p).to_pylist()]
    for q, ln in examples.items():
        question, answer = ln.split(" | ")[1], ln.split(" | ")[2]
        assert any(
            r["qtype"] == q and r["question"] == question and r["answer"].startswith(answer.rstrip("…"))
            for r in data
        ), q


def test_counts_balance_backend_holdout_audit_citation(release):
    text = (release / "README.md").read_text()
    table = stats.counts(release)
    assert stats.counts_table(table) in _section(text, "Counts")
    assert "486,704" in text and "18,891" in text and "19,097" in text
    assert "![Rows per question type and split](counts.png)" in text
    bal = stats.yes_no_balance(release)
    assert f"| object_yes_no | {bal['train']['object_yes_no']:.3f} |" in text
    ob = stats.option_balance(release)
    assert f"| object_either_or | {ob['train']['object_either_or']:.3f} |" in text
    vis = _section(text, "How visibility was obtained")
    assert "`geometry`" in vis and "no occlusion model" in vis
    h = holdout.make_holdout(release)
    held = _section(text, "Held-out objects (zero-shot)")
    for s in h["sets"]:
        assert f"| {s['id']} | {', '.join(s['types'])} |" in held
    assert "most common" in held.lower() and "long summary" in held
    assert "| object_yes_no | valid_seen |" in _section(text, "Leakage audit")
    cite = _section(text, "Citation")
    assert "2306.09922" in cite and "DeChant" in cite and "Akinola" in cite and "Bauer" in cite
    assert "shridhar2020alfred" in cite and "CVPR" in cite
    assert "MIT" in _section(text, "Licence")


def test_every_section_of_the_template_is_filled_by_the_code():
    """The card's words are its template: a section no code fills is dead prose, and a field the
    code leaves out is an error, never a "$name" in a card."""
    import inspect

    src = inspect.getsource(card)
    assert [n for n in card._sections() if f'"{n}"' not in src] == []
    with pytest.raises(KeyError, match="schema"):
        card.fill("facts", generator="7.0")
    assert card.entries("backends")["thor"].startswith("AI2-THOR 2.1.0")


def test_backends_per_split_from_the_manifest():
    m = {"inputs": {"replay": {"train": {"backend": "cache,geometry"}, "valid_seen": {"backend": "thor"}}}}
    assert card_tables.find_backends(m) == {"train": ["cache", "geometry"], "valid_seen": ["thor"]}
    text = card.visibility_section(card_tables.find_backends(m))
    assert "- `cache`:" in text and "- `geometry`:" in text and "- `thor`:" in text
    assert "unknown" in card.visibility_section({})


def test_card_is_deterministic(release):
    before = (release / "README.md").read_bytes()
    card.write_card(release)
    assert (release / "README.md").read_bytes() == before == card.render_card(release).encode()


def test_card_without_optional_files_says_how_to_add_them(tmp_path):
    rel = write_release(tmp_path / "r")
    text = card.render_card(rel)
    assert "qagen holdout" in text and "qagen audit" in text and "counts.png" not in text


def test_card_command(tmp_path):
    rel = write_release(tmp_path / "r")
    res = CliRunner().invoke(app, ["card", str(rel)])
    assert res.exit_code == 0, res.output
    assert (rel / "README.md").read_text() == card.render_card(rel)


def _yn(split, ep, scene, k, t, answer):
    r = row(split, ep, "object_yes_no", k, f"was there a {t.lower()}?", answer, objects=(t,))
    return r | {"scene": scene}


def test_in_scene_negatives_are_counted_from_the_rows(tmp_path):
    eo = row("train", "t1", "object_either_or", 0, "was there a cup or a bowl?", "bowl", ("cup", "bowl"),
             ("Cup", "Bowl")) | {"scene": "FloorPlan2"}
    rel = write_rows(tmp_path / "r", {
        "train": [_yn("train", "t0", "FloorPlan1", 0, "Apple", "yes"),
                  _yn("train", "t0", "FloorPlan1", 1, "Mug", "no"),
                  eo, _yn("train", "t2", "FloorPlan2", 0, "Cup", "yes")],
        # another episode of FloorPlan1 saw the Mug that t0 was asked about; nobody saw a Kettle there
        "valid_seen": [_yn("valid_seen", "s0", "FloorPlan1", 0, "Mug", "yes"),
                       _yn("valid_seen", "s0", "FloorPlan1", 1, "Kettle", "no")],
    })
    m = read_json(rel / "manifest.json")
    got = card_tables.object_negatives(rel, m, ["train", "valid_seen"])
    assert got == {
        "train": {"object_yes_no": {"negatives": 1, "in_scene": 1},
                  "object_either_or": {"negatives": 1, "in_scene": 1}},
        "valid_seen": {"object_yes_no": {"negatives": 1, "in_scene": 0},
                       "object_either_or": {"negatives": 0, "in_scene": 0}},
    }


def test_the_rules_section_says_the_releases_own_rules(release, tmp_path):
    """The figures of "How the questions are drawn" are the release's rules record, not the code's:
    change the record and the card follows; drop a rule and its bullet goes."""
    text = _section((release / "README.md").read_text(), "How the questions are drawn")
    rules = read_json(release / "rules.json")
    o = rules["objects"]
    assert f"widened by {o['near_margin_m']:g} m and {o['near_margin_deg']:g}°" in text
    assert f"at most {o['yes_no_negative_share_pct']} % of an episode's candidate negatives" in text
    assert f"({', '.join(o['trusted_containers'])}: precision ≥ {o['trusted_precision']:g}" in text
    assert "its `rules.json`, as its build wrote them" in text

    import shutil

    other = tmp_path / "r"
    shutil.copytree(release, other)
    o2 = o | {"near_margin_m": 0.45, "yes_no_negative_share_pct": 30, "out_of_scene_pairs": None,
              "trusted_containers": None}
    write_json(other / "rules.json", rules | {"objects": o2, "own_caps": {"object_yes_no": 4}})
    changed = _section(card.render_card(other), "How the questions are drawn")
    assert "widened by 0.45 m and" in changed and "at most 30 % of an episode's" in changed
    assert "pairs when none of them is of its own scene" not in changed
    assert "a closed container hides what it holds" in changed and "precision ≥" not in changed
    assert "At most 10 questions (4 of `object_yes_no`) per type and episode" in changed


def test_a_card_without_previous_json_says_how_to_add_it(release):
    text = _section((release / "README.md").read_text(), "Changes since the previous release")
    assert "`qagen previous` writes it" in text


def test_a_made_or_older_release_keeps_its_card(release, tmp_path):
    """`qagen card` never re-renders an old card with today's code: a release of another generator
    whose card differs, and a release SHA256SUMS records, are refused in one line, untouched."""
    from qagen.plumbing.errors import DataError
    from qagen.plumbing.releases import record_sums

    old = tmp_path / "old"
    shutil.copytree(release, old)
    m = read_json(old / "manifest.json")
    write_json(old / "manifest.json", m | {"generator_version": "3.0"})
    (old / "README.md").write_text("the card it was made with\n")
    with pytest.raises(DataError, match=r"README\.md: old was made by generator 3\.0.*stays as it was"):
        card.write_card(old)
    assert (old / "README.md").read_text() == "the card it was made with\n"

    made = tmp_path / "releases" / "v9"
    shutil.copytree(release, made)
    card.write_card(made)  # being made: written
    record_sums(made)
    card.write_card(made)  # made, and this code renders the same bytes: nothing to refuse
    (made / "README.md").write_text("edited by hand\n")
    with pytest.raises(DataError, match=r"v9 is a made release \(SHA256SUMS records it\)"):
        card.write_card(made)
    assert (made / "README.md").read_text() == "edited by hand\n"
