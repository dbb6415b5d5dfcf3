"""The thresholds the docs promise, written as numbers: a test compares a measurement with these,
never with the constant of the module under test, so lowering a floor in the code fails a test
(tests/test_documented_thresholds.py) instead of lowering the test with it."""

from __future__ import annotations

# docs/replay-fidelity.md, the "floor" rows (geometry replay against what ALFRED recorded)
FIDELITY_FLOORS = {"goto_pose": 0.995, "target_visible": 0.97, "first_pickup_in_bbox": 0.90,
                   "receptacle_visible": 0.95}
MAX_MEDIAN_PICKUP_ERROR_PX = 10.0
MIN_MEDIAN_IOU = 0.55  # overall and for movable targets
MIN_TYPE_IOU, MIN_TYPE_N = 0.30, 20  # no movable type with at least 20 interactions below 0.30
# "Trusted to hide what they hold (precision >= 0.95 on train and both valid splits)"
TRUSTED_PRECISION = 0.95

# README "Leakage audit" and docs/place-baselines.md: best text-only baseline per kind of answer
AUDIT_TARGETS = {"yes_no": 0.55, "either_or": 0.60}
