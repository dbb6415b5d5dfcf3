"""The numbers README.md and the release card state about releases/v1 are the manifest's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from qagen.fileio import read_json
from qagen.schema import QA_SPLITS, QTYPES, QUESTION_QTYPES

ROOT = Path(__file__).resolve().parent.parent
RELEASE = ROOT / "releases" / "v1"
pytestmark = pytest.mark.skipif(not (RELEASE / "manifest.json").exists(), reason="no releases/v1")
SPLITS = (*QA_SPLITS, "ood")


def _n(text: str) -> int:
    return int(text.replace(",", "").strip("* "))


@pytest.fixture(scope="module")
def manifest():
    return read_json(RELEASE / "manifest.json")


@pytest.fixture(scope="module")
def readme():
    return (ROOT / "README.md").read_text()


def test_the_row_total(manifest, readme):
    total = sum(s["rows"] for s in manifest["splits"].values())
    stated = re.findall(r"releases/v1/\*\* is the static corpus: ([\d,]+) rows", readme)
    assert [_n(x) for x in stated] == [total]
    card = (RELEASE / "README.md").read_text()
    assert [_n(x) for x in re.findall(r"^- rows: ([\d,]+) in", card, re.M)] == [total]


def test_the_episode_counts(manifest, readme):
    m = re.search(r"^([\d,]+) episodes \(train ([\d,]+), valid_seen ([\d,]+), valid_unseen ([\d,]+)\), "
                  r"(none|[\d,]+) excluded", readme, re.M)
    assert m, "README's corpus counts no longer open with the episode counts"
    eps = [manifest["splits"][s]["episodes"] for s in QA_SPLITS]
    assert [_n(x) for x in m.groups()[:4]] == [sum(eps), *eps]
    excluded = len(manifest["excluded"])
    assert (m.group(5) == "none") == (excluded == 0) and (m.group(5) == "none" or _n(m.group(5)) == excluded)


def test_the_counts_table(manifest, readme):
    rows = {}
    section = readme.split("## Corpus counts", 1)[1].split("\n## ", 1)[0]
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and (cells[0] in QTYPES or cells[0] in ("**total**", "nine question types")):
            rows[cells[0]] = cells[1:]
    assert set(QTYPES) <= set(rows), "the counts table misses a qtype"
    for q in QTYPES:
        assert [_n(c) for c in rows[q]] == [manifest["splits"][s]["counts"].get(q, 0) for s in SPLITS], q
    assert [_n(c) for c in rows["**total**"]] == [manifest["splits"][s]["rows"] for s in SPLITS]
    nine = [sum(manifest["splits"][s]["counts"].get(q, 0) for q in QUESTION_QTYPES) for s in QA_SPLITS]
    assert [_n(c) for c in rows["nine question types"][:3]] == nine


def test_what_the_readme_says_is_explained(readme):
    # words a reader meets in the tools' output, each explained once
    assert "ood: 100 fixed out-of-distribution questions (no episode)" in readme
    assert "`rederived_rows`" in readme
    assert "never human sentences" not in readme  # short summaries are ALFRED's task descriptions
    assert "## When something goes wrong" in readme
