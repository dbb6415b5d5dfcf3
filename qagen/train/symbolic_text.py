"""The ``symbolic_tokens`` source: an episode's replay states written as words (each type at its
first sight, each action target when the targets change, and optionally each object instance and
the heat / cool / clean plan steps), embedded like the question's (see :mod:`qagen.train.features`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qagen.plumbing.text import ACTION_WORDS, camel_words, object_type, object_words, words_of_type
from qagen.sources.replay_tables import states_path

from .feature_base import FeatureMissing, FeatureSource, read_instances, read_states
from .targets import PLAN_STEP_VERBS, episodes_path, read_targets


def target_words(target: str) -> str:
    """A target token as words: "PickupObject:Vase" → "pick up vase",
    "PutObject>SinkBasin" → "put into sink basin", "GotoLocation:countertop" → "go to countertop"."""
    for sep, join in ((">", " into "), (":", " ")):
        if sep in target:
            action, obj = target.split(sep, 1)
            verb = ACTION_WORDS.get(action) or PLAN_STEP_VERBS.get(action) or " ".join(camel_words(action))
            return verb + join + object_words(obj)
    return " ".join(camel_words(target)) or target.lower()


def state_phrases(targets: list[str]) -> list[str]:
    """One state's targets as phrases. An action's object and its receptacle make one phrase
    ("PutObject:Watch", "PutObject>Dresser" → "put watch into dresser"), since the questions
    name both in one step ("did you put the watch on the dresser?"): apart, "put watch" and
    "put into dresser" would leave the pairing to be inferred from their order."""
    recs = dict(t.split(">", 1) for t in targets if ">" in t)
    objs = {t.split(":", 1)[0] for t in targets if ":" in t}
    out = []
    for t in targets:
        if ">" in t:
            if t.split(">", 1)[0] not in objs:  # a receptacle without its object: alone
                out.append(target_words(t))
        elif ":" in t and t.split(":", 1)[0] in recs:
            out.append(f"{target_words(t)} into {object_words(recs[t.split(':', 1)[0]])}")
        else:
            out.append(target_words(t))
    return out


# The counting questions ask 0 to 3 of a type and never a sliced or cracked one (a state change
# makes pieces): a 4th instance says "more than 3", later ones and pieces would only lengthen the text.
MAX_INSTANCE = 4
UNCOUNTED_SUFFIXES = ("Sliced", "Cracked")


def seen_phrases(vis: list[str], ids: list[str] | None, seen: set[str], counts: dict[str, int]) -> list[str]:
    """The phrases of one state's first sights. Without ``ids``: each type the first time it is
    visible ("apple"). With ``ids`` (the state's visible instances): besides, each later instance
    of a type the first time it is visible, numbered ("apple 2", "apple 3"), so "how many apples
    did you see?" is the highest number, 1 for the type alone, 0 for none (up to
    :data:`MAX_INSTANCE`; pieces of a sliced or cracked object are not numbered). The first instance is
    the type's own first mention, so the nine types' text is the same words with the later
    instances left out (and a type in view without a named instance is only that mention)."""
    out = []
    if ids is None:
        for t in vis:
            if t not in seen:
                seen.add(t)
                out.append(words_of_type(t))
        return out
    by_type: dict[str, list[str]] = {}
    for i in sorted(ids):
        by_type.setdefault(object_type(i), []).append(i)
    # the state's types in its visible_types order, then any instance whose type it does not list
    for t in [*vis, *sorted(set(by_type) - set(vis))]:
        if t not in seen:  # the type's first mention: its first instance, or an unnamed one
            seen.add(t)
            out.append(words_of_type(t))
        for i in by_type.pop(t, ()):
            if i not in seen:
                seen.add(i)
                counts[t] = counts.get(t, 0) + 1
                if 1 < counts[t] <= MAX_INSTANCE and not t.endswith(UNCOUNTED_SUFFIXES):
                    out.append(f"{words_of_type(t)} {counts[t]}")
    return out


def episode_words(
    visible: list[list[str]],
    targets: list[list[str]] | None,
    max_words: int,
    instances: list[list[str]] | None = None,
) -> str:
    """The episode as comma-separated phrases in state order (see the module doc), capped at
    ``max_words`` words; the cap keeps whole phrases. ``instances`` (per state, the visible
    instance ids): first sights per instance, numbered (:func:`seen_phrases`)."""
    seen: set[str] = set()
    counts: dict[str, int] = {}
    prev: list[str] = []
    phrases: list[str] = []
    for k, vis in enumerate(visible):
        ts = targets[k] if targets is not None else []
        if ts and ts != prev:
            phrases += state_phrases(ts)
        prev = ts
        phrases += seen_phrases(vis, instances[k] if instances is not None else None, seen, counts)
    out: list[str] = []
    n = 0
    for p in phrases:
        w = len(p.split()) + 1  # its comma
        if n + w > max_words:
            break
        out.append(p)
        n += w
    return ", ".join(out)


class SymbolicTokenFeatures(FeatureSource):
    kind = "symbolic_tokens"
    tokens = True

    def __init__(self, replay: str | Path, max_words: int, instances: bool = False, plan_steps: bool = False):
        self.replay = Path(replay)
        self.max_words = int(max_words)
        self.instances, self.plan_steps = bool(instances), bool(plan_steps)
        self.shape = (0, 0, 0)  # no bridge: the model embeds the words
        self._states: dict[str, dict[str, tuple[list[str], list[list[str]]]]] = {}
        self._targets: dict[str, dict[str, list[list[str]]] | None] = {}
        self._instances: dict[str, dict[str, list[list[str]]]] = {}

    def _split(self, split: str):
        if split not in self._states:
            self._states[split] = read_states(self.replay, split)
            self._targets[split] = (
                read_targets(self.replay, split, self.plan_steps)
                if episodes_path(self.replay, split).exists()
                else None
            )
            if self.instances:
                self._instances[split] = read_instances(self.replay, split)
        return self._states[split], self._targets[split]

    def frames(self, split: str, episode_id: str, task_path: str = "") -> str:  # type: ignore[override]
        states, targets = self._split(split)
        if episode_id not in states:
            raise FeatureMissing(f"{states_path(self.replay, split)}: no states for episode {episode_id}")
        acts, vis = states[episode_id]
        per_state = None
        if targets is not None:
            per_state = targets.get(episode_id)
            if per_state is None or len(per_state) != len(acts):
                raise FeatureMissing(
                    f"{episodes_path(self.replay, split)}: episode {episode_id} has "
                    f"{'no low actions' if per_state is None else f'{len(per_state)} targets'} "
                    f"for {len(acts)} states"
                )
        ids = self._instances[split][episode_id] if self.instances else None
        return episode_words(vis, per_state, self.max_words, ids)

    def describe(self) -> dict[str, Any]:
        # the two options only when on: a checkpoint of the nine types' protocol reads as before
        extra = {k: True for k in ("instances", "plan_steps") if getattr(self, k)}
        return {**super().describe(), "max_words": self.max_words, **extra}


# ---------------------------------------------------------------- precomputed
