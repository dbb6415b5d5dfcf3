"""What a release of generator 2 or later changed since ``releases/v1``, for its dataset card.

Everything here reads the release's own files, except the two things that are fixed facts about
the generator: the confusable pairs it avoided (``qagen/data/confusable.json``) and what the
context baselines reached on ``releases/v1`` (measured once, ``docs/place-baselines.md``; v1's
own ``audit.json`` predates them and stays as committed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.schema import OOD_SPLIT

from .stats import read_split

OBJECT_QTYPES = ("object_yes_no", "object_either_or")
# releases/v1, best context baseline per type: (valid_seen, valid_unseen) — docs/place-baselines.md.
V1_CONTEXT_BEST = {
    "object_yes_no": (0.998, 0.778),
    "object_either_or": (0.986, 0.948),
    "simple_action_yes_no": (0.793, 0.756),
    "complex_action_yes_no": (0.770, 0.753),
    "simple_action_either_or": (0.807, 0.775),
}


def object_negatives(release: Path, manifest: dict[str, Any], splits: list[str]) -> dict[str, dict[str, Any]]:
    """Per split and object qtype: how many negatives (a yes/no "no", an either/or's wrong option)
    there are, and how many name a type that an episode of the same scene saw (a "yes", or an
    either/or answer, anywhere in the release). Those are the in-scene negatives: a model that
    memorised which types a scene holds cannot reject them."""
    seen: set[tuple[str, str]] = set()
    negatives: dict[str, dict[str, list[tuple[str, str]]]] = {}
    for split in [s for s in splits if s != OOD_SPLIT]:
        t = read_split(release, split, ["qtype", "scene", "answer", "choices", "objects"], manifest)
        t = t.filter(pc.is_in(t.column("qtype"), pa.array(OBJECT_QTYPES)))
        negatives[split] = {q: [] for q in OBJECT_QTYPES}
        d = t.to_pydict()
        for q, scene, answer, choices, objects in zip(
            d["qtype"], d["scene"], d["answer"], d["choices"], d["objects"], strict=True
        ):
            if q == "object_yes_no":
                (seen.add if answer == "yes" else negatives[split][q].append)((scene, objects[0]))
            else:
                i = choices.index(answer)
                seen.add((scene, objects[i]))
                negatives[split][q].append((scene, objects[1 - i]))
    return {
        split: {q: {"negatives": len(v), "in_scene": sum(p in seen for p in v)} for q, v in by.items()}
        for split, by in negatives.items()
    }


def _negatives_table(counts: dict[str, dict[str, Any]]) -> str:
    lines = ["| split | " + " | ".join(f"{q} negatives | in-scene" for q in OBJECT_QTYPES) + " |",
             "|---|" + "---:|---:|" * len(OBJECT_QTYPES)]
    for split, by in counts.items():
        cells = []
        for q in OBJECT_QTYPES:
            n, k = by[q]["negatives"], by[q]["in_scene"]
            cells += [f"{n:,}", f"{k:,} ({k / n:.1%})" if n else "0"]
        lines.append(f"| {split} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _context_table(audit: dict[str, Any] | None) -> str:
    if not audit or "context_baselines" not in audit:
        return ("_This release's `audit.json` has no context baselines; `qagen audit RELEASE --write-card` "
                "adds them._")
    lines = ["| qtype | valid_seen, v1 → this release | valid_unseen, v1 → this release |",
             "| --- | ---: | ---: |"]
    for q, (v1_seen, v1_unseen) in V1_CONTEXT_BEST.items():
        cells = []
        for split, before in (("valid_seen", v1_seen), ("valid_unseen", v1_unseen)):
            c = audit["qtypes"].get(q, {}).get("splits", {}).get(split, {}).get("context")
            cells.append(f"{before:.3f} → " + ("–" if c is None else f"{c['best']:.3f}"))
        lines.append(f"| {q} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _paper_share(manifest: dict[str, Any]) -> str:
    """Whether the nine question types keep 85 % of the paper's counts on every split."""
    from .stats import PAPER_TOTALS, question_total

    share = {s: question_total(manifest["splits"][s]["counts"]) / n for s, n in PAPER_TOTALS.items()
             if s in manifest["splits"]}
    if all(v >= 0.85 for v in share.values()):
        return " The nine question types stay above 85 % of the paper's counts."
    return (" The nine question types are at " + ", ".join(f"{100 * v:.1f} % ({s})" for s, v in share.items())
            + " of the paper's counts.")


def _confusable_pairs() -> list[list[str]]:
    from qagen.plumbing.fileio import read_json

    return read_json(Path(__file__).parents[1] / "data" / "confusable.json")["pairs"]


def changes_section(release: Path, manifest: dict[str, Any], splits: list[str],
                    audit: dict[str, Any] | None) -> str:
    """The card's "What changed since v1" section."""
    counts = object_negatives(release, manifest, splits)
    pairs = _confusable_pairs()
    total = sum(by["object_yes_no"]["negatives"] for by in counts.values())
    inside = sum(by["object_yes_no"]["in_scene"] for by in counts.values())
    return "\n".join([
        "`releases/v1` could be answered from the place alone: any frame shows the kind of room (kitchen, "
        "living room, bedroom, bathroom), every valid_seen scene is also a train scene, and v1's negatives "
        "were types absent from the scene and steps common in other rooms, so a model that recognised the "
        "room or the scene answered most questions without remembering the episode. This release keeps "
        "the question types and the row format and changes where negatives come from:",
        "",
        "- **Negatives plausible for the room type.** Object negatives are types that occur in train scenes "
        "of the same room type; action negatives are steps (and, for complex actions, human sentences) from "
        "train episodes of the same room type; either/or distractors likewise. The priors are fitted per "
        "room type, so within a room type each object type and each step is a \"yes\" about as often as a "
        "\"no\", and an either/or option is the answer about half the times it is offered.",
        "- **In-scene negatives the robot surely did not see.** A type of the episode's own scene may be a "
        "negative only when the replay is sure it was never in view: every instance has a known position "
        "and none came within the visibility rule widened by 0.3 m and 10° at any state. A type without a "
        "known position is never a negative in its own scene. Of the object yes/no negatives, "
        f"{inside:,} of {total:,} ({inside / max(total, 1):.1%}) name a type that an episode of the same "
        "scene saw: negatives a model that memorised the scene cannot reject. Counted from the rows, per "
        "split and object type (a lower bound on the in-scene negatives: a type of the scene that no "
        "episode of the release saw is not counted):",
        "",
        _negatives_table(counts),
        "",
        f"- **Confusable names.** {len(pairs)} pairs of types that ALFRED's annotators call by each other's "
        "words (measured on the train annotations) never form an either/or pair, and a type is never a "
        "negative while its partner was seen; complex action questions use only annotation sentences that "
        "name the step's object or its partner. The pairs: "
        + ", ".join(f"{a}–{b}" for a, b in pairs) + ".",
        "- **Both sides of the object draws are fitted** (generator 2.1). Per room type, each object type "
        "has a weight for being drawn as a positive and a factor on its weight as a negative, fitted "
        "together on train so that its expected \"yes\" and \"no\" counts meet. Positive weights alone "
        "(generator 2.0) could not balance a type that is a candidate negative far more often than it is "
        "seen (a cart in a bathroom, a statue in a kitchen).",
        "- **Object yes/no asks at most 45 % of an episode's candidate negatives** (generator 2.2). With "
        "fewer candidates every one is drawn whatever its weight, and the fit cannot balance: a bathroom "
        "has 6–11 candidate negatives, and asking five of them left its types 70 % one answer on train "
        "(50 % now). This costs 6 % of the object yes/no rows on train, 8 % on valid_seen and 11 % on "
        "valid_unseen. From 2.2 on, each question type also draws from its own random stream, so a "
        "change to one type's draws leaves the others' questions as they were.",
        "- **Action negatives are fitted too** (generator 2.3). Each plan step has, beside its positive "
        "weight, a fitted factor on its train count as a same-verb negative for the simple action types: "
        "every step of a short plan is asked, so a step common in the room (\"go to the countertop\") "
        "could not be made a \"no\" as often as a \"yes\" by its positive weight alone.",
        "- **Five object either/or pairs per episode** (v1: up to ten). With ten, an episode asks about "
        "nearly every type it saw, so a type seen in every episode of its room type (a bathroom's toilet) "
        "would be the answer whenever offered; with five, the per-room weights can balance it."
        + _paper_share(manifest),
        "- **What is still answerable from the place.** On valid_seen, whose scenes are all train scenes, "
        "the object questions still follow from the scene: within one scene most types are seen in nearly "
        "every episode or in nearly none. Priors fitted per scene were tried and made it worse "
        "(qagen's `docs/v2-negatives.md`); the table below and the audit say where the targets are missed.",
        "- **The audit measures the place.** Besides the text-only baselines, context baselines fitted on "
        "train know the room type and the scene (Leakage audit, below). Their best accuracy per type, on "
        "`releases/v1` (measured once, qagen's `docs/place-baselines.md`) and on this release:",
        "",
        _context_table(audit),
    ])


__all__ = ["OBJECT_QTYPES", "V1_CONTEXT_BEST", "changes_section", "object_negatives"]
