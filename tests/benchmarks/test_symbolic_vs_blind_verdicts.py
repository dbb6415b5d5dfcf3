"""benchmarks/train_symbolic_vs_blind.py's verdicts and report on fixed, hand-made scores: the
leads, the margins a run must meet (symbolic over blind by --margin; over scene by 15 object / 10
action points with --require-scene-margins), the place arms' yes/no ceiling (0.60) and the exit
code, through ``--report-only`` over result files written here (no training, no torch)."""

from __future__ import annotations

import pytest

from qagen.plumbing.fileio import read_json, write_json

from ..extras import need
from ..scripts import load_script

bench = load_script("benchmarks/train_symbolic_vs_blind.py", "symbolic_vs_blind_verdicts")
from benchmarks.train_report import _lead  # noqa: E402  (the report's leads: benchmarks/train_report.py)

SPLITS = ("valid_seen", "valid_unseen")


def _scores(obj: float, act: float, yes_no: float = 0.5) -> dict:
    """One arm's scores on one split: the two categories and two yes/no types."""
    return {
        "category:object": {"accuracy": obj, "n": 100},
        "category:action": {"accuracy": act, "n": 100},
        "object_yes_no": {"accuracy": yes_no, "n": 60},
        "simple_action_yes_no": {"accuracy": 0.5, "n": 40},
    }


def _run(per_split: dict) -> dict:
    """A result.json as a worker writes it: ``per_split[split][arm]`` = that arm's scores."""
    arms = per_split[SPLITS[0]]
    runs, curves = {}, {}
    for arm in arms:
        scores = {s: per_split[s][arm] for s in SPLITS}
        runs[arm] = {"features": arm, "train_seconds": 1.0, "eval_seconds": 1.0, "steps": 10,
                     "episodes": 3, "examples_per_epoch": 30, "final_loss": 0.5, "scores": scores,
                     "config": f"{arm}/config.json", "eval_cmd": f"qagen eval {arm}"}
        curves[arm] = [{"epoch": 1, "step": 10, "scores": scores}]
    return {"runs": runs, "curves": curves, "cpu_capability": None}


def _good() -> dict:
    """Symbolic 90 / 80 %, scene 60 / 60 %, blind 50 / 50 % (object / action), every split."""
    return {s: {"blind": _scores(0.5, 0.5), "scene": _scores(0.6, 0.6), "symbolic": _scores(0.9, 0.8)}
            for s in SPLITS}


def _report(tmp_path, seeds: dict[str, dict], *flags: str) -> tuple[int, dict, str]:
    need("stats")  # the report draws the learning curves
    out = tmp_path / "bench"
    for key, per_split in seeds.items():
        write_json(out / f"seed-{key}" / "result.json", _run(per_split))
    arms = ",".join(a for a in bench.ARMS if a in next(iter(seeds.values()))[SPLITS[0]])
    rc = bench.main(["--release", str(tmp_path / "no-release"), "--replay", str(tmp_path / "no-replay"),
                     "--out", str(out), "--seeds", ",".join(seeds), "--arms", arms, "--report-only", *flags])
    return rc, read_json(out / "report.json"), (out / "report.md").read_text()


def test_lead_is_points_per_category_both_have():
    a = {"category:object": {"accuracy": 0.981}, "category:action": {"accuracy": 0.797}}
    b = {"category:object": {"accuracy": 0.5}, "category:action": {"accuracy": 0.604}}
    assert _lead(a, b) == {"object": 48.1, "action": 19.3}
    assert _lead(a, {"category:object": {"accuracy": 0.6}}) == {"object": 38.1}  # no action in b
    assert _lead(b, a) == {"object": -48.1, "action": -19.3}
    temporal = {"category:temporal": {"accuracy": 1.0}}
    assert _lead({**a, **temporal}, {**b, **temporal}) == {"object": 48.1, "action": 19.3}


def test_clear_leads_pass_every_verdict(tmp_path):
    rc, rep, md = _report(tmp_path, {"0": _good(), "1": _good()}, "--require-scene-margins")
    assert rc == 0 and rep["passed"] is True
    assert rep["scene_margins_met"] is True and rep["place_yes_no_ok"] is True
    assert rep["lead_points"]["symbolic_over_scene"]["1"]["valid_unseen"] == {"object": 30.0, "action": 20.0}
    assert rep["lead_points"]["symbolic_over_blind"]["0"]["valid_seen"] == {"object": 40.0, "action": 30.0}
    spread = rep["lead_spread"]["symbolic_over_scene"]["valid_seen"]["object"]
    assert spread == {"mean": 30.0, "sd": 0.0, "min": 30.0, "worst_run": "0", "runs": 2}
    assert ("Lead, symbolic over scene, seed 0 (points): valid_seen: object +30.0, action +20.0; "
            "valid_unseen: object +30.0, action +20.0 (target: object +15, action +10)") in md
    assert "Lead, symbolic over blind, seed 1 (points): valid_seen: object +40.0, action +30.0" in md
    assert "| symbolic over scene | valid_seen | object | 0 | +30.0 | +30.0 ± 0.0 | 2 |" in md


def test_a_lead_exactly_at_the_target_passes(tmp_path):
    edge = _good()
    edge["valid_unseen"]["scene"] = _scores(0.75, 0.7)  # 90 - 75 = 15, 80 - 70 = 10: the targets
    edge["valid_seen"]["blind"] = _scores(0.8, 0.7)  # 10 points over blind on each: --margin
    rc, rep, _ = _report(tmp_path, {"0": edge}, "--require-scene-margins")
    assert rep["lead_points"]["symbolic_over_scene"]["0"]["valid_unseen"] == {"object": 15.0, "action": 10.0}
    assert rep["lead_points"]["symbolic_over_blind"]["0"]["valid_seen"] == {"object": 10.0, "action": 10.0}
    assert rc == 0 and rep["passed"] is True and rep["scene_margins_met"] is True


@pytest.mark.parametrize("scene,category", [((0.751, 0.6), "object"), ((0.6, 0.701), "action")])
def test_a_scene_lead_under_its_target_in_one_run_fails_only_when_required(tmp_path, scene, category):
    short = _good()
    short["valid_unseen"]["scene"] = _scores(*scene)  # 14.9 object, or 9.9 action points
    seeds = {"0": _good(), "1": short}
    rc, rep, md = _report(tmp_path, seeds, "--require-scene-margins")
    assert rc == 1 and rep["passed"] is False and rep["scene_margins_met"] is False
    worst = rep["lead_spread"]["symbolic_over_scene"]["valid_unseen"][category]
    assert worst["min"] == {"object": 14.9, "action": 9.9}[category] and worst["worst_run"] == "1"
    # without the switch the scene margins are reported, not required
    rc, rep, _ = _report(tmp_path, seeds)
    assert rc == 0 and rep["passed"] is True and rep["scene_margins_met"] is False


def test_a_blind_lead_under_the_margin_fails(tmp_path):
    short = _good()
    short["valid_seen"]["blind"] = _scores(0.5, 0.701)  # action 9.9 points over blind
    rc, rep, md = _report(tmp_path, {"0": short})
    assert rc == 1 and rep["passed"] is False
    assert "valid_seen: object +40.0, action +9.9" in md and "(needed: +10.0)" in md
    rc, rep, _ = _report(tmp_path, {"0": short}, "--margin", "9.9")
    assert rc == 0 and rep["passed"] is True


def test_a_category_missing_from_a_split_fails_the_blind_margin(tmp_path):
    gap = _good()
    for arm in ("blind", "symbolic"):
        del gap["valid_unseen"][arm]["category:action"]  # nothing scored: no lead to show
    rc, rep, _ = _report(tmp_path, {"0": gap})
    assert rep["lead_points"]["symbolic_over_blind"]["0"]["valid_unseen"] == {"object": 40.0}
    assert rc == 1 and rep["passed"] is False


@pytest.mark.parametrize("accuracy,ok", [(0.6, True), (0.61, False)])
def test_the_place_arms_best_yes_no_type_against_its_ceiling(tmp_path, accuracy, ok):
    leak = _good()
    leak["valid_unseen"]["scene"] = _scores(0.6, 0.6, yes_no=accuracy)  # object_yes_no of the scene arm
    leak["valid_seen"]["symbolic"] = _scores(0.9, 0.8, yes_no=0.99)  # the symbolic arm's do not count
    rc, rep, md = _report(tmp_path, {"0": leak})
    assert rep["place_yes_no_ok"] is ok
    assert rep["place_yes_no_max"]["0"]["scene"]["valid_unseen"] == {"qtype": "object_yes_no",
                                                                     "accuracy": accuracy}
    assert rep["place_yes_no_max"]["0"]["blind"]["valid_seen"]["accuracy"] == 0.5
    assert rc == 0 and rep["passed"] is True  # reported beside the verdict, not part of it
    assert (f"Best yes/no type of the place arms, seed 0: blind valid_seen object_yes_no 50.0; "
            f"blind valid_unseen object_yes_no 50.0; scene valid_seen object_yes_no 50.0; "
            f"scene valid_unseen object_yes_no {100 * accuracy:.1f} (at most 60 expected)") in md


def test_without_the_place_arms_there_is_no_scene_or_yes_no_verdict(tmp_path):
    only = {s: {"blind": _scores(0.5, 0.5), "symbolic": _scores(0.9, 0.8)} for s in SPLITS}
    only["valid_seen"]["blind"] = _scores(0.5, 0.5, yes_no=0.7)
    rc, rep, _ = _report(tmp_path, {"0": only})
    assert rep["scene_margins_met"] is None and "symbolic_over_scene" not in rep["lead_points"]
    assert rep["place_yes_no_ok"] is False  # blind alone still counts as a place arm
    assert rc == 0 and rep["passed"] is True
