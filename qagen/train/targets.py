"""What each state's action acts on, for the symbolic frames: "perfect perception" of the targets.

Visible types alone cannot answer "did you pick up the vase?" (a vase seen is not a vase
picked up), so the symbolic frame also carries, per state, the targets of the action taken
from it: ``"<LowAction>:<objectType>"`` for the low action's object (and ``"<LowAction>><type>"``
for its receptacle), and ``"GotoLocation:<arg>"`` while the state belongs to a GotoLocation
high step. They are read from the episodes table the build reads
(``<replay>/episodes/<split>.parquet``); state ``k`` is the state before low action ``k`` (the
states table has one row per low action plus the final ``End`` state).
"""

from __future__ import annotations

from pathlib import Path

import orjson
import pyarrow.parquet as pq

from qagen.plumbing.text import object_type
from qagen.sources.replay_tables import episodes_path

# Plan steps whose verb no low action says: heating is "open microwave, put apple into microwave,
# turn on microwave, ...", never "heat". With ``plan_steps`` the step's own token ("HeatObject:apple",
# the plan's argument) opens its first state, as "did you heat the apple?" names it.
PLAN_STEP_VERBS = {"HeatObject": "heat", "CoolObject": "cool", "CleanObject": "clean"}


def state_targets(episode: dict, plan_steps: bool = False) -> list[list[str]]:
    """One list of target tokens per state (low actions + the final state, which has none);
    ``plan_steps``: a heat, cool or clean step's token first in the state its first low action
    is taken from."""
    goto = {
        int(h["high_idx"]): str(h["args"][0])
        for h in episode.get("high_pddl", ())
        if h.get("action") == "GotoLocation" and h.get("args")
    }
    steps = {
        int(h["high_idx"]): f"{h['action']}:{h['args'][0]}"
        for h in episode.get("high_pddl", ())
        # an empty argument (ALFRED has a few "CoolObject: ['']") names nothing: no phrase
        if plan_steps and h.get("action") in PLAN_STEP_VERBS and h.get("args") and h["args"][0]
    }
    out: list[list[str]] = []
    for low in episode["low_actions"]:
        t = []
        if int(low["high_idx"]) in steps:
            t.append(steps.pop(int(low["high_idx"])))
        if low.get("object_id"):
            t.append(f"{low['action']}:{object_type(low['object_id'])}")
        if low.get("receptacle_object_id"):
            t.append(f"{low['action']}>{object_type(low['receptacle_object_id'])}")
        if int(low["high_idx"]) in goto:
            t.append(f"GotoLocation:{goto[int(low['high_idx'])]}")
        out.append(t)
    out.append([])
    return out


def read_targets(replay: str | Path, split: str, plan_steps: bool = False) -> dict[str, list[list[str]]]:
    """episode_id → per-state target tokens, for the split's ok episodes (``plan_steps``: see
    :func:`state_targets`)."""
    path = episodes_path(replay, split)
    if not path.exists():
        raise FileNotFoundError(f"{path}: episodes table not found (the symbolic targets need it)")
    names = pq.read_schema(path).names
    for c in ("episode_id", "status", "episode"):
        if c not in names:
            raise ValueError(f"{path}: column {c!r} missing")
    d = pq.read_table(path, columns=["episode_id", "status", "episode"]).to_pydict()
    out = {}
    for ep, status, text in zip(d["episode_id"], d["status"], d["episode"], strict=True):
        if status != "ok":
            continue
        try:
            out[ep] = state_targets(orjson.loads(text), plan_steps)
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{path}: episode {ep}: field 'low_actions' unreadable ({e})") from e
    return out
