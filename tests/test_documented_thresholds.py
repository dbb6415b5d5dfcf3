"""The code grades by its own constants; each is the documented number (tests/documented.py) or
stricter, so a floor lowered in the code fails here and not silently in the data tests."""

from __future__ import annotations

from pathlib import Path

from qagen.release import audit
from replay import containment, report

from . import documented as doc

ROOT = Path(__file__).resolve().parent.parent


def test_the_replay_report_keeps_the_documented_floors():
    assert set(report.FLOORS) == set(doc.FIDELITY_FLOORS)
    assert all(report.FLOORS[k] >= v for k, v in doc.FIDELITY_FLOORS.items()), report.FLOORS
    assert report.MAX_MEDIAN_PICKUP_ERROR_PX <= doc.MAX_MEDIAN_PICKUP_ERROR_PX
    assert report.MIN_MEDIAN_IOU >= doc.MIN_MEDIAN_IOU
    assert report.MIN_TYPE_IOU >= doc.MIN_TYPE_IOU and report.MIN_TYPE_N <= doc.MIN_TYPE_N


def test_containment_trusts_at_the_documented_precision():
    assert containment.TRUSTED_PRECISION >= doc.TRUSTED_PRECISION


def test_the_audit_targets_are_the_documented_ones():
    assert audit.TARGETS == doc.AUDIT_TARGETS  # a looser target would pass a leakier corpus


def test_the_documented_floors_are_the_ones_the_fidelity_doc_prints():
    """docs/replay-fidelity.md's floor rows are the numbers written in tests/documented.py."""
    text = (ROOT / "docs" / "replay-fidelity.md").read_text()
    f = doc.FIDELITY_FLOORS
    row = (f"| floor | ≥ {f['goto_pose']:.2%} | ≥ {f['target_visible']:.2%} "
           f"| ≥ {f['first_pickup_in_bbox']:.2%} | < {doc.MAX_MEDIAN_PICKUP_ERROR_PX:g} px "
           f"| ≥ {f['receptacle_visible']:.2%} |")
    assert row.replace("%", " %") in text
    assert (f"| floor | | ≥ {doc.MIN_MEDIAN_IOU:.2f} | ≥ {doc.MIN_MEDIAN_IOU:.2f} | | | | | none below "
            f"{doc.MIN_TYPE_IOU:.2f} |") in text
    assert f"precision ≥ {doc.TRUSTED_PRECISION:.2f}" in text

