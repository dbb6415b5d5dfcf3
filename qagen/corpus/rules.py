"""The rules a build asks by, as data: what it writes to ``<release>/rules.json`` beside the
manifest (:data:`qagen.plumbing.releases.RULES_FILE`), and what ``validate`` and the dataset card
read back (:func:`qagen.plumbing.releases.release_rules`) instead of asking which generator made
the release.

Why a file of its own and not a manifest key: the newest release must rebuild byte for byte,
manifest included, and its manifest was written before builds recorded their rules. A build
always writes ``rules.json``; a release without one (made before) takes its rules from the frozen
table ``qagen/data/release_rules.json`` by its generator version, and that table's entry for the
generator at hand must equal what this module writes (``tests/qagen/corpus/test_rules.py``).
"""

from __future__ import annotations

from typing import Any

from qagen.plumbing.schema import ANNOTATION_COLUMNS, QA_COLUMNS
from replay.geometry import NEAR_ANGLE_MARGIN_DEG, NEAR_RANGE_MARGIN
from replay.objects import TRUSTED_CONTAINERS

from .qtypes import TABLE
from .questions.objects import EITHER_OR_NEGATIVES_PERCENT, OUT_OF_SCENE_PAIRS, YES_NO_NEGATIVES_PERCENT


def build_rules() -> dict[str, Any]:
    """The rules of this code's builds (the manifest holds the run's own ``max_per_type``):

    * ``own_caps``: per qtype the most questions an episode asks whatever ``max_per_type``;
    * ``columns``: the row columns, in order;
    * ``annotations``: those of them the annotations config holds (the analysis columns), not
      the question shards;
    * ``objects``: the object states (the replay's visibility rule widened by ``near_margin_m``
      and ``near_margin_deg``; the container types trusted to hide what they hold, at or over
      ``trusted_precision``) and the limits on object negatives (shares of an episode's
      candidates; pairs when none is of its own scene)."""
    from replay.containment import TRUSTED_PRECISION

    return {
        "own_caps": {q: t.most for q, t in sorted(TABLE.items()) if t.most is not None},
        "columns": list(QA_COLUMNS),
        "annotations": list(ANNOTATION_COLUMNS),
        "objects": {
            "in_scene_negatives": True,
            "near_margin_m": NEAR_RANGE_MARGIN,
            "near_margin_deg": NEAR_ANGLE_MARGIN_DEG,
            "trusted_containers": sorted(TRUSTED_CONTAINERS),
            "trusted_precision": TRUSTED_PRECISION,
            "yes_no_negative_share_pct": YES_NO_NEGATIVES_PERCENT,
            "either_or_negative_share_pct": EITHER_OR_NEGATIVES_PERCENT,
            "out_of_scene_pairs": OUT_OF_SCENE_PAIRS,
        },
    }


__all__ = ["build_rules"]
