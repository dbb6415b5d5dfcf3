"""README.md's learning results are the runs' files: each number of its "Results: the trainer"
section is recomputed here from docs/runs/*/ (each run's result.json, or the report.json the
benchmark wrote) and found in the README, and the extended types' margins in
docs/train-results.md's table as well. The recomputation is written out here, not taken from the
benchmarks, so a report that changed its arithmetic would disagree with the files."""

from __future__ import annotations

import re
import statistics
from pathlib import Path

import pytest

from qagen.corpus.extended import NAMES as EXTENDED
from qagen.plumbing.fileio import read_json

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "docs" / "runs"
YES_NO = ("object_yes_no", "simple_action_yes_no", "complex_action_yes_no")
PLACE_ARMS = ("blind", "scene")
ARMS = ("blind", "scene", "symbolic")


@pytest.fixture(scope="module")
def results() -> str:
    """README.md's section on the trainer (up to the next section)."""
    text = (ROOT / "README.md").read_text()
    start = text.index("## Results: the trainer")
    return text[start:text.index("\n## ", start + 1)]


def _pts(a: float, b: float = 0.0) -> float:
    return round(100 * (a - b), 1)


def test_the_trainers_worst_run_means_and_place_arms_are_the_ten_runs(results):
    files = sorted((RUNS / "train-v4-match").glob("seed-*/result.json"))
    runs = [read_json(f) for f in files]
    assert [f.parent.name for f in files] == [f"seed-{s}-{c}" for s in range(5) for c in ("avx2", "default")]
    assert {r["cpu_capability"] for r in runs} == {"avx2", "default"}
    assert "five seeds each under two CPU kernel paths" in results and "**worst of the ten runs**" in results
    splits = ("valid_seen", "valid_unseen")
    sym = [{s: r["runs"]["symbolic"]["scores"][s] for s in splits} for r in runs]
    scene = [{s: r["runs"]["scene"]["scores"][s] for s in splits} for r in runs]
    acc = lambda sc, c: sc[f"category:{c}"]["accuracy"]  # noqa: E731
    worst = {c: min(_pts(acc(a[s], c), acc(b[s], c)) for a, b in zip(sym, scene, strict=True) for s in splits)
             for c in ("object", "action")}
    assert f"+{worst['object']:.1f} points on\nobject and +{worst['action']:.1f} on action" in results
    assert worst == {"object": 45.8, "action": 19.3}  # what the README has said since these runs
    mean = {c: [round(100 * statistics.fmean(acc(r[s], c) for r in sym), 1) for s in splits]
            for c in ("object", "action")}
    o, a = mean["object"], mean["action"]
    assert f"mean object {o[0]:.1f} / {o[1]:.1f} %, action {a[0]:.1f} /\n{a[1]:.1f} %" in results
    best = max(r["runs"][arm]["scores"][s][q]["accuracy"] for r in runs for arm in PLACE_ARMS
               for s in splits for q in YES_NO)
    assert 0.5 < best <= 0.6  # at chance, under the benchmark's 0.60 ceiling
    assert f"(best yes/no type {100 * best:.1f} %)" in results


def test_the_zero_shot_table_is_the_three_seeds(results):
    z = read_json(RUNS / "zero-shot-v5" / "report.json")
    assert z["args"]["release"] == "releases/v5" and "on `releases/v5`" in results
    seeds = sorted(z["seeds"])
    assert seeds == ["0", "1", "2"] and "over three seeds" in results
    rows = {ln.split(" | ")[0].lstrip("| ").split(" (")[0]: ln for ln in results.splitlines()
            if ln.startswith("| ") and " ± " in ln}
    arms = ("keep", "temporal", "nontemporal", "drop", "reference")
    assert set(rows) == set(arms)
    for arm in arms:
        cells = []
        for split in ("seen", "unseen"):
            recall = [z["seeds"][k]["runs"][arm]["zero_shot"][split]["held_out"]["held_out_recall"]
                      for k in seeds]
            assert all(r["n"] > 0 for r in recall)
            xs = [100 * r["hits"] / r["n"] for r in recall]
            cells.append(f"{statistics.fmean(xs):.1f} ± {statistics.stdev(xs):.1f} ({min(xs):.1f})")
        assert rows[arm].endswith(f" | {cells[0]} | {cells[1]} |"), (arm, rows[arm], cells)
    # the held-out train episodes keep all their questions, or none: a clear gap between the arms
    assert rows["keep"] != rows["drop"] and "0.0 ± 0.0 (0.0)" in rows["drop"]


def _extended() -> tuple[dict, dict]:
    """Per extended type and split: the best place arm's exact match % over both seeds, and the
    symbolic arm's per seed, from the report the benchmark wrote."""
    rep = read_json(RUNS / "train-v6-extended" / "report.json")
    assert rep["args"]["extended"] == "releases/v6/extended" and rep["args"]["seeds"] == "0,1"
    place: dict = {}
    sym: dict = {}
    for runs in rep["runs"].values():
        for arm, r in runs.items():
            for split, per_q in r["extended_scores"].items():
                for q, v in per_q.items():
                    if q.startswith("category:"):
                        continue
                    if arm in PLACE_ARMS:
                        cell = place.setdefault(q, {})
                        cell[split] = max(cell.get(split, 0.0), v["accuracy"])
                    else:
                        sym.setdefault(q, {}).setdefault(split, []).append(v["accuracy"])
    assert set(sym) == set(place) == set(EXTENDED)
    assert all(len(per) == 2 for q in sym.values() for per in q.values())  # two seeds
    return place, sym


def _margins() -> dict[str, list[float]]:
    """The symbolic arm's worse run minus the best place arm, points, valid_seen and valid_unseen:
    a difference of the percentages as shown (rounded to 0.1), as the benchmark's report takes it."""
    place, sym = _extended()
    pct = lambda x: round(100 * x, 1)  # noqa: E731
    return {q: [round(pct(min(sym[q][s])) - pct(place[q][s]), 1) for s in ("valid_seen", "valid_unseen")]
            for q in sym}


def test_the_extended_types_summary_is_the_worst_runs_margins(results):
    m = _margins()
    assert "(`--extended releases/v6/extended`, seeds 0, 1 on one machine)" in results
    learnt = [x for q in ("object_state_yes_no", "take_out", "seen_by") for x in m[q]]
    lo, hi = min(learnt), max(learnt)
    text = " ".join(results.split())  # the paragraph's line breaks fall anywhere
    assert f"by {lo:+.0f} to {hi:+.0f} points on object states, take-out and seen-by" in text
    assert f"{min(m['count']):+.0f} to {max(m['count']):+.0f} on counting" in text
    order = m["order_yes_no"] + m["order_either_or"]
    assert max(order) < 0.5 and "none on order" in text  # no margin that rounds above zero
    assert lo >= 30 and max(m["count"]) < 10  # the gap between the learnt types and counting


def test_the_extended_table_of_train_results_is_the_report():
    doc = (ROOT / "docs" / "train-results.md").read_text()
    start = doc.index("### Results: the extended types, six epochs, two seeds")
    doc = doc[start:doc.index("\n#", start + 1)]
    place, sym = _extended()
    margins = _margins()
    splits = ("valid_seen", "valid_unseen")
    pct = lambda x: f"{100 * x:.1f}"  # noqa: E731
    signed = lambda x: f"{x:+.1f}".replace("-", "−")  # noqa: E731 (the table's minus sign)
    for q in sym:
        line = next((ln for ln in doc.splitlines() if ln.startswith(f"| `{q}` |")), None)
        assert line, f"docs/train-results.md: no row for {q}"
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[2] == " / ".join(pct(place[q][s]) for s in splits), (q, cells)
        for seed in (0, 1):
            assert cells[3 + seed] == " / ".join(pct(sym[q][s][seed]) for s in splits), (q, seed, cells)
        assert cells[5] == " / ".join(signed(x) for x in margins[q]), (q, cells)



def test_the_trainers_table_of_train_results_is_the_ten_runs():
    """docs/train-results.md's table of the ten runs (the README's source): each run's row and the
    mean ± sd row, recomputed from each result.json."""
    doc = (ROOT / "docs" / "train-results.md").read_text()
    rows = {ln.split(" | ")[0].lstrip("| "): ln for ln in doc.splitlines()
            if re.match(r"\| (\d-(avx2|default)|mean ± sd) \|", ln)}
    files = sorted((RUNS / "train-v4-match").glob("seed-*/result.json"))
    assert len(files) == 10 and len(rows) == 11
    splits, cats = ("valid_seen", "valid_unseen"), ("object", "action")
    acc = lambda r, arm, s, c: 100 * r["runs"][arm]["scores"][s][f"category:{c}"]["accuracy"]  # noqa: E731
    sym, lead = [], []
    for f in files:
        r = read_json(f)
        cells = [" / ".join(f"{acc(r, arm, s, c):.1f}" for c in cats) for arm in ARMS for s in splits]
        leads = [" / ".join(f"{_pts(acc(r, 'symbolic', s, c) / 100, acc(r, 'scene', s, c) / 100):+.1f}"
                            for c in cats) for s in splits]
        run = f.parent.name.removeprefix("seed-")
        want = f"| {run} | " + " | ".join(", ".join(cells[i:i + 2]) for i in (0, 2, 4)) + \
            f" | {', '.join(leads)} |"
        assert rows[run] == want
        sym.append({(s, c): acc(r, "symbolic", s, c) for s in splits for c in cats})
        lead.append({(s, c): acc(r, "symbolic", s, c) - acc(r, "scene", s, c) for s in splits for c in cats})

    def ms(xs: list[dict], k, sign: str = "") -> str:
        v = [x[k] for x in xs]
        return f"{statistics.fmean(v):{sign}.1f} ± {statistics.stdev(v):.1f}"

    cell = lambda xs, sign="": ", ".join(" / ".join(ms(xs, (s, c), sign) for c in cats)  # noqa: E731
                                         for s in splits)
    assert rows["mean ± sd"] == f"| mean ± sd | | | {cell(sym)} | {cell(lead, '+')} |"
