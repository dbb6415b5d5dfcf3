"""What generator 3 changed, for its dataset card: containment measured against ALFRED's
expert, three states per object type, and the rows of the previous release its rules would no
longer ask (``previous_rows``, written to ``<release>/previous.json`` by ``qagen previous``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from qagen.corpus.visibility import STATES, SURELY_SEEN, SURELY_UNSEEN, load_visibility
from qagen.plumbing.fileio import read_json, write_json
from qagen.plumbing.schema import QA_SPLITS

from .stats import read_split

OBJECT_QTYPES = ("object_yes_no", "object_either_or")
PREVIOUS_FILE = "previous.json"


def previous_rows(previous: str | Path, replay: str | Path) -> dict[str, Any]:
    """Per split and object qtype: the rows of release ``previous`` that this replay's states
    would no longer ask — a "yes" (an either/or answer) whose type is not surely seen, a "no" (an
    either/or's other option) whose type is not surely unseen."""
    previous = Path(previous)
    manifest = read_json(previous / "manifest.json")
    out: dict[str, Any] = {"release": previous.name, "splits": {}}
    for split in QA_SPLITS:
        vis = load_visibility(replay, split)
        t = read_split(previous, split, ["qtype", "episode_id", "answer", "choices", "objects"], manifest)
        d = t.filter(pc.is_in(t.column("qtype"), pa.array(OBJECT_QTYPES))).to_pydict()
        by = {q: {"rows": 0, "yes_not_surely_seen": 0, "no_not_surely_unseen": 0, "no_longer_asked": 0}
              for q in OBJECT_QTYPES}
        for q, eid, answer, choices, objects in zip(d["qtype"], d["episode_id"], d["answer"], d["choices"],
                                                     d["objects"], strict=True):
            v = vis.get(eid)
            if q == "object_yes_no":
                yes, no = (objects[0], None) if answer == "yes" else (None, objects[0])
            else:
                i = choices.index(answer)
                yes, no = objects[i], objects[1 - i]
            c = by[q]
            c["rows"] += 1
            bad_yes = yes is not None and (v is None or v.state(yes) != SURELY_SEEN)
            bad_no = no is not None and (v is None or v.state(no) != SURELY_UNSEEN)
            c["yes_not_surely_seen"] += bad_yes
            c["no_not_surely_unseen"] += bad_no
            c["no_longer_asked"] += bad_yes or bad_no
        out["splits"][split] = by
    return out


def write_previous(release: str | Path, previous: str | Path, replay: str | Path) -> Path:
    path = Path(release) / PREVIOUS_FILE
    write_json(path, previous_rows(previous, replay))
    return path


def _containment_table(fidelity: dict[str, Any] | None) -> str:
    c = (fidelity or {}).get("containment")
    if not c:
        return "_This release's `fidelity.json` has no containment table (`replay report --alfred` adds it)._"
    from replay.report import containment_markdown  # the table `replay report` prints

    return containment_markdown(c)


def states_table(manifest: dict[str, Any]) -> str:
    lines = ["| split | " + " | ".join(STATES) + " |", "| --- |" + " ---: |" * len(STATES)]
    for split in QA_SPLITS:
        st = manifest["splits"].get(split, {}).get("object_states")
        if st:
            lines.append(f"| {split} | " + " | ".join(f"{st[k]:.1f}" for k in STATES) + " |")
    return "\n".join(lines)


def _previous_table(prev: dict[str, Any] | None) -> str:
    if not prev:
        return "_No `previous.json` beside this release (`qagen previous` writes it)._"
    lines = ["| split | qtype | rows | \"yes\" not surely seen | \"no\" not surely unseen "
             "| no longer asked |",
             "| --- | --- | ---: | ---: | ---: | ---: |"]
    for split, by in prev["splits"].items():
        for q, c in by.items():
            n = c["rows"]
            share = f" ({c['no_longer_asked'] / n:.1%})" if n else ""
            lines.append(f"| {split} | {q} | {n:,} | {c['yes_not_surely_seen']:,} "
                         f"| {c['no_not_surely_unseen']:,} "
                         f"| {c['no_longer_asked']:,}{share} |")
    return "\n".join(lines)


def v3_section(release: Path, manifest: dict[str, Any]) -> str:
    """The card's "What changed in generator 3" section."""
    fidelity = read_json(release / "fidelity.json") if (release / "fidelity.json").is_file() else None
    prev = read_json(release / PREVIOUS_FILE) if (release / PREVIOUS_FILE).is_file() else None
    name = prev["release"] if prev else "the previous release"
    return "\n".join([
        "Object answers now rest only on what the replay can vouch for. ALFRED does not record what a "
        "closed fridge, cabinet or drawer holds; the replay infers it from the geometry, and that guess "
        "is now graded against ALFRED's own expert, which picks up only what it sees: a first pickup made "
        "while a container it opened is open says the object was inside, one with nothing open says it "
        "was not.",
        "",
        "- **Containment measured and modelled.** A static container's interior is a box in its own "
        "frame fitted on train's pickups (an object resting on a dresser's top is no longer taken for "
        "the contents of the drawer beneath). Graded on every first pickup, before the replay's pickup "
        "correction (the valid splits are held out):",
        "",
        _containment_table(fidelity),
        "",
        "- **Three states per episode and object type.** *Surely seen*: in view at some state while not "
        "inferred inside any closed container. *Surely unseen*: absent from the scene, or every instance "
        "placed and none within the visibility rule widened by 0.3 m and 10° at any state, where only a "
        "closed container of a trusted type (precision ≥ 0.95 on train and both valid splits) may hide "
        "what it holds and every other container counts as open. *Uncertain*: neither; never asked, "
        "neither as a \"yes\", nor as a \"no\", nor as an either/or option. Types per episode in each "
        "state, on average (of its scene's types and its room type's universe):",
        "",
        states_table(manifest),
        "",
        "- **Fewer candidate negatives, so tighter limits.** With the uncertain types gone, an episode "
        "has fewer in-scene candidate negatives, and asking most of few candidates draws each whatever "
        "its fitted weight. Object yes/no now asks at most 35 % of an episode's candidates (was 45 %) "
        "and object either/or at most 40 % (was no limit), and both sides of every object draw include "
        "each type with exactly the probability the priors fit assumes (systematic sampling "
        "proportional to the fitted weights; a sequential weighted draw includes heavy types less "
        "often than their weight says). Both keep the text-only and room-type baselines within their "
        "targets (Leakage audit, below) and cost object rows (Counts, below).",
        f"- **Rows of `{name}` that these rules would no longer ask**, per split and object type (its "
        "other question types are unchanged by this):",
        "",
        _previous_table(prev),
    ])


__all__ = ["PREVIOUS_FILE", "previous_rows", "states_table", "v3_section", "write_previous"]
