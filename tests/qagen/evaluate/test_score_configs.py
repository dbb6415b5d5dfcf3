"""``qagen score`` on a release that carries the extended config (releases/v6's shape): the config
folder's predictions are graded per type, those of the newest release's every extended type too,
and the release scores the config's rows beside the nine types' when they are given."""

from __future__ import annotations

from pathlib import Path

import orjson
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.evaluate.score import score
from qagen.plumbing.fileio import read_json
from qagen.plumbing.releases import named_configs, release_dirs

from ..shard_edit import split_table

ROOT = Path(__file__).parents[3]
RELEASES = release_dirs(ROOT / "releases")
NEWEST_CARRIES = bool(RELEASES) and "extended" in named_configs(read_json(RELEASES[-1] / "manifest.json"))


WRONG = {"yes": "no", "no": "yes", "0": "1", "1": "2", "2": "3", "3": "0"}


def _predictions(rows, wrong_every: int):
    """One prediction per row: the answer, but every ``wrong_every``-th row of each type wrong."""
    seen, preds, right = {}, [], {}
    for r in rows:
        k = seen[r["qtype"]] = seen.get(r["qtype"], -1) + 1
        ok = k % wrong_every != 0
        pred = r["answer"] if ok else (r["choices"][1] if r["choices"] and r["answer"] == r["choices"][0]
                                       else r["choices"][0] if r["choices"]
                                       else WRONG.get(r["answer"], "a spoon" if r["answer"] != "a spoon"
                                                      else "a fork"))
        right.setdefault(r["qtype"], []).append(ok)
        preds.append({"question_id": r["question_id"], "prediction": pred})
    return preds, {q: sum(v) / len(v) for q, v in right.items()}


def _score_cli(folder: Path, rows, tmp_path: Path) -> tuple[dict, dict]:
    preds, want = _predictions(rows, 3)
    path = tmp_path / "preds.jsonl"
    path.write_bytes(b"".join(orjson.dumps(p) + b"\n" for p in preds))
    args = ["score", str(path), "--release", str(folder), "--splits", "valid_seen", "--json"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    return orjson.loads(r.stdout), want


def test_score_grades_predictions_of_the_config_rows_per_type(v6, tmp_path):
    _, release = v6
    folder = release / "extended"
    rows = split_table(folder, "valid_seen").to_pylist()
    report, want = _score_cli(folder, rows, tmp_path)
    got = report["scores"]["seen"]
    assert {q: got[q]["accuracy"] for q in want} == pytest.approx(want)
    assert {q: got[q]["n"] for q in want} == {q: sum(r["qtype"] == q for r in rows) for q in want}
    assert report["problems"]["missing"] == report["problems"]["unknown"] == 0
    assert "category:temporal" in got  # the types' records are known while the folder is scored




@pytest.mark.skipif(not NEWEST_CARRIES, reason="the newest release carries no extended config")
def test_score_grades_every_extended_type_of_the_newest_release(tmp_path):
    """count (exact 0-3) and take_out (an object, exact) too, which the hand-made replay never asks."""
    folder = RELEASES[-1] / "extended"
    rows = split_table(folder, "valid_seen").to_pylist()
    report, want = _score_cli(folder, rows, tmp_path)
    got = report["scores"]["seen"]
    assert set(want) == {"order_yes_no", "order_either_or", "count", "object_state_yes_no", "take_out",
                         "seen_by"}
    assert {q: got[q]["accuracy"] for q in want} == pytest.approx(want)
    assert set(report["baselines"]["seen"]) == set(want)  # the config's own audit.json


def test_score_on_the_release_takes_the_rows_of_the_configs_it_carries(v6, tmp_path):
    """--release <release>: extended predictions are scored beside the nine types' when given, and
    not expected when none is."""
    _, release = v6
    nine = split_table(release, "valid_seen").to_pylist()
    extended = split_table(release / "extended", "valid_seen").to_pylist()
    preds, right = _predictions(nine, 10**9)  # every nine-type answer right but each type's first
    alone = score(release, preds, splits=["valid_seen"])
    assert alone["problems"]["missing"] == 0 and alone["coverage"]["valid_seen"]["expected"] == len(nine)
    assert not {r["qtype"] for r in extended} & set(alone["scores"]["seen"])
    more, want = _predictions(extended, 3)
    both = score(release, preds + more, splits=["valid_seen"])
    assert both["problems"]["missing"] == both["problems"]["unknown"] == 0
    assert both["coverage"]["valid_seen"]["expected"] == len(nine) + len(extended)
    got = both["scores"]["seen"]
    assert {q: got[q]["accuracy"] for q in want} == pytest.approx(want)
    nine_alone = alone["scores"]["seen"]["object_yes_no"]["accuracy"]
    assert got["object_yes_no"]["accuracy"] == pytest.approx(right["object_yes_no"]) == nine_alone
    # half the extended predictions: the rest of the config's rows are missing, not unknown
    part = score(release, preds + more[::2], splits=["valid_seen"])
    assert part["problems"]["missing"] == len(more) - len(more[::2]) and part["problems"]["unknown"] == 0
