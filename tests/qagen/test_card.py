"""qagen.card: the dataset card's front matter, sections, data-derived tables and stability."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from qagen import card, card_sections, holdout, stats
from qagen.audit import audit
from qagen.cli import app
from qagen.fileio import write_json
from qagen.schema import QA_COLUMNS

from .release_synth import RELEASE_V1, write_release


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    rel = write_release(tmp_path_factory.mktemp("c") / "r")
    stats.write_stats(rel)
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
    assert [f["name"] for f in meta["dataset_info"]["features"]] == list(QA_COLUMNS)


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


def test_backends_per_split_from_the_manifest():
    m = {"inputs": {"replay": {"train": {"backend": "cache,geometry"}, "valid_seen": {"backend": "thor"}}}}
    assert card.find_backends(m) == {"train": ["cache", "geometry"], "valid_seen": ["thor"]}
    text = card_sections.visibility_section(card.find_backends(m))
    assert "- `cache`:" in text and "- `geometry`:" in text and "- `thor`:" in text
    assert "unknown" in card_sections.visibility_section({})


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


@pytest.mark.skipif(not (RELEASE_V1 / "manifest.json").exists(), reason="releases/v1 not built yet")
def test_committed_card_is_current():
    assert (RELEASE_V1 / "README.md").read_text() == card.render_card(RELEASE_V1)
