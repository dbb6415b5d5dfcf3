"""qagen.release.stats: counts per split x qtype, the Markdown table, the PNG figure and the command."""

from __future__ import annotations

import io
from collections import Counter
from pathlib import Path

import pytest
from PIL import Image
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.fileio import read_json
from qagen.release import stats

from ...extras import need
from ..release_synth import row, write_release, write_rows


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    return write_release(tmp_path_factory.mktemp("rel") / "r", rows_per_shard=700)


def test_counts_match_the_rows_written(release):
    manifest = read_json(release / "manifest.json")
    got = stats.counts(release)
    assert list(got) == ["train", "valid_seen", "valid_unseen", "ood"]
    for split, entry in manifest["splits"].items():
        assert got[split] == entry["counts"]  # counted by the writer from its own rows
    # More than one shard per split: counting must add them all up.
    assert sum(s["split"] == "train" for s in manifest["shards"]) > 1


def test_counts_read_the_shards_not_the_manifest(tmp_path):
    rows = [row("train", "e1", "object_yes_no", k, "q?", "yes") for k in range(3)]
    rel = write_rows(tmp_path / "r", {"train": rows})
    manifest = read_json(rel / "manifest.json")
    manifest["splits"]["train"]["counts"] = {"object_yes_no": 99}
    from qagen.plumbing.fileio import write_json

    write_json(rel / "manifest.json", manifest)
    assert stats.counts(rel) == {"train": {"object_yes_no": 3}}


def test_table_has_every_cell_totals_and_paper(release):
    table = stats.counts(release)
    md = stats.counts_table(table)
    lines = md.splitlines()
    assert lines[0] == "| qtype | train | valid_seen | valid_unseen | ood |"
    by_q = {ln.split(" | ")[0].lstrip("| "): ln for ln in lines[2:]}
    assert by_q["object_yes_no"].split(" | ")[1] == f"{table['train']['object_yes_no']:,}"
    total = sum(table["valid_seen"].values())
    assert f"**{total:,}**" in by_q["**total**"]
    paper = by_q["paper, nine question types"]
    assert "486,704" in paper and "18,891" in paper
    # Ours beside it counts the nine question types only, not the summaries.
    nine = sum(n for q, n in table["valid_seen"].items() if q not in ("short_summary", "long_summary"))
    assert by_q["nine question types"].split(" | ")[2] == f"{nine:,}"


def test_yes_no_balance(tmp_path):
    rows = [row("valid_seen", "e", "object_yes_no", k, "q", "yes" if k < 3 else "no") for k in range(4)]
    rows += [row("valid_seen", "e", "simple_action_yes_no", k, "q", "no") for k in range(2)]
    rel = write_rows(tmp_path / "r", {"valid_seen": rows})
    assert stats.yes_no_balance(rel) == {"valid_seen": {"object_yes_no": 0.75, "simple_action_yes_no": 0.0}}


def test_png_is_a_stable_image_of_the_counts(release):
    need("stats")
    table = stats.counts(release)
    a, b = stats.counts_png(table), stats.counts_png(table)
    assert a == b
    img = Image.open(io.BytesIO(a))
    assert img.format == "PNG" and img.size[0] >= 600
    assert b"Software" not in a and b"matplotlib" not in a.lower()
    changed = {s: dict(c) for s, c in table.items()}
    changed["train"]["object_yes_no"] *= 10
    assert stats.counts_png(changed) != a


def _files(folder):
    """Every file under ``folder`` with its bytes: what a command must leave as it found it."""
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_stats_command_prints_the_table_and_writes_nothing(release):
    before = _files(release)
    assert len(before) > 2  # the manifest and the shards
    res = CliRunner().invoke(app, ["stats", str(release)])
    assert res.exit_code == 0, res.output
    assert "| object_either_or |" in res.output and "paper, nine question types" in res.output
    assert "wrote" not in res.output
    assert _files(release) == before


def test_stats_command_writes_the_figure_into_out_only(release, tmp_path):
    need("stats")
    before = _files(release)
    res = CliRunner().invoke(app, ["stats", str(release), "--out", str(tmp_path / "fig")])
    assert res.exit_code == 0, res.output
    assert res.output.splitlines()[-1] == f"wrote {tmp_path / 'fig' / 'counts.png'}"
    assert (tmp_path / "fig" / "counts.png").read_bytes() == stats.counts_png(stats.counts(release))
    assert _files(release) == before


def test_stats_command_writes_into_the_release_when_out_names_it(tmp_path):
    need("stats")
    rel = write_rows(tmp_path / "r", {"train": [row("train", "e", "object_yes_no", 0, "q", "no")]})
    res = CliRunner().invoke(app, ["stats", str(rel), "--out", str(rel)])  # as make release does
    assert res.exit_code == 0, res.output
    assert (rel / "counts.png").read_bytes() == stats.counts_png({"train": {"object_yes_no": 1}})


@pytest.mark.parametrize("name", ["v6", "v7"])
def test_a_made_releases_figure_is_what_stats_draws(name):
    """make release draws counts.png with --out into the release: the same bytes as committed."""
    need("stats")
    rel = Path(__file__).resolve().parents[3] / "releases" / name
    if not (rel / "counts.png").is_file():
        pytest.skip(f"no releases/{name}/counts.png")
    assert stats.counts_png(stats.counts(rel)) == (rel / "counts.png").read_bytes()


def test_missing_release_is_a_clean_error(tmp_path):
    need("stats")  # `qagen stats` checks its extra first
    res = CliRunner().invoke(app, ["stats", str(tmp_path / "nope")])
    assert res.exit_code == 1
    assert "manifest.json" in res.output and "Traceback" not in res.output
    with pytest.raises(stats.ReleaseError, match="manifest.json"):
        stats.counts(tmp_path)


def test_missing_shard_names_the_file(tmp_path):
    rel = write_rows(tmp_path / "r", {"train": [row("train", "e", "object_yes_no", 0, "q", "no")]})
    (rel / "train/part-00000.parquet").unlink()
    with pytest.raises(stats.ReleaseError, match="part-00000.parquet"):
        stats.counts(rel)


def test_counter_sanity_against_raw_rows(release):
    import pyarrow.parquet as pq

    raw = Counter()
    for p in sorted((release / "valid_unseen").glob("*.parquet")):
        raw.update(pq.read_table(p, columns=["qtype"]).column("qtype").to_pylist())
    assert stats.counts(release)["valid_unseen"] == dict(raw)


def test_option_balance(tmp_path):
    e = "object_either_or"
    rows = [row("train", "e", e, 0, "q", "apple", choices=["apple", "mug"])]
    rows += [row("train", "e", e, k, "q", "mug", choices=["apple", "mug"]) for k in (1, 2, 3)]
    rel = write_rows(tmp_path / "r", {"train": rows})
    assert stats.option_balance(rel) == {"train": {e: 0.25}}
