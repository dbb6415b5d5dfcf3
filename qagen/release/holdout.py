"""Held-out object sets for the paper's zero-shot protocol (``<release>/holdout.json``).

A model is trained on questions about every object but on no summary that mentions a held-out
object, then asked to summarize episodes that do. An episode mentions a type when its long
summary (the plan, in the generator's words) or one of its short summaries (the annotators'
words) does: annotators call a mug a "cup" and a dish sponge a "sponge" in tasks whose long
summary names neither, and a short summary kept for training would put a held-out word in
the decoder's output. The paper holds out objects the robot moves,
so candidates are *movable* types: those an ALFRED task picks up or carries, read from the
task paths (``<task_type>-<object>-<movable receptacle>-<receptacle>-<scene>``; fields 2 and 3,
state suffixes dropped). A receptacle such as Sofa or BathtubBasin is never held out. Of the
movable types, the 30 mentioned in the most episodes are the
candidates, after the 2 most common (Knife and ButterKnife: a knife is in every slicing task,
too frequent to hold out without losing much of the training set). Three disjoint sets of
five are drawn from them with a permutation seeded by ``seed``.

A type is "mentioned" when one of its words — the type name split into words, the generator's
name for it (``qagen.plumbing.text.words_of_type``), plus the names people use for it in ALFRED's
annotations ("keys" for KeyChain, "couch" for Sofa) — occurs as whole words in the summary,
singular or plural. Over-matching is the safe side: a summary
excluded by a loose alias only shrinks the training set, it never leaks a held-out object.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.fileio import write_json
from qagen.plumbing.schema import QA_SPLITS, SUMMARY_QTYPES
from qagen.plumbing.text import STATE_SUFFIXES, type_words

from .stats import ReleaseError, read_manifest, read_split, release_splits

# Version 2: candidates are movable types (version 1 ranked every type and mixed in receptacles).
HOLDOUT_VERSION = 2
N_SKIP, N_CANDIDATES, N_SETS, SET_SIZE = 2, 30, 3, 5

_TOKEN = re.compile(r"[a-z0-9]+")
_MAX_WORDS = 4


def _plurals(phrase: str) -> set[str]:
    return {phrase, phrase + "s", phrase + "es"}


def _grams(text: str) -> set[str]:
    toks = _TOKEN.findall(text.lower())
    return {" ".join(toks[i : i + n]) for n in range(1, _MAX_WORDS + 1) for i in range(len(toks) - n + 1)}


def _normalize(word: str) -> str:
    return " ".join(_TOKEN.findall(word.lower()))


def summary_mentions(text: str, words: Iterable[str]) -> bool:
    """Whether ``text`` contains one of ``words`` as whole words (case-insensitive, plural allowed)."""
    grams = _grams(text)
    return any(not _plurals(_normalize(w)).isdisjoint(grams) for w in words)


def _episode_summaries(release: Path, split: str, manifest: dict) -> dict[str, str]:
    """episode_id -> its long and short summaries joined."""
    t = read_split(release, split, ["episode_id", "qtype", "answer"], manifest)
    t = t.filter(pc.is_in(t.column("qtype"), pa.array(list(SUMMARY_QTYPES))))
    out: dict[str, list[str]] = {}
    for ep, ans in zip(t.column("episode_id").to_pylist(), t.column("answer").to_pylist(), strict=True):
        out.setdefault(ep, []).append(ans)
    return {ep: "\n".join(v) for ep, v in sorted(out.items())}


def _object_types(release: Path, splits: list[str], manifest: dict) -> list[str]:
    """Types the corpus's questions name, less state variants: an "AppleSliced" is an apple (its
    summaries say "sliced apple", which mention the apple too), so it is held out with Apple or not at all."""
    types: set[str] = set()
    for split in splits:
        col = read_split(release, split, ["objects"], manifest).column("objects")
        types.update(x for x in pc.unique(pc.list_flatten(col)).to_pylist() if x)
    return sorted(t for t in types if not t.endswith(STATE_SUFFIXES))


def movable_types(release: Path, splits: list[str], manifest: dict) -> list[str]:
    """Types some task of the release picks up or carries: the object and the movable receptacle
    of its task paths (``pick_two_obj_and_place-AppleSliced-Bowl-Fridge-1`` -> Apple, Bowl)."""
    types: set[str] = set()
    for split in splits:
        col = read_split(release, split, ["task_path"], manifest).column("task_path")
        for path in pc.unique(col).to_pylist():
            fields = (path or "").split("/")[0].split("-")
            if len(fields) < 5:
                raise ReleaseError(
                    f"{release}/{split}: field task_path: {path!r} is not "
                    "<task_type>-<object>-<movable>-<receptacle>-<scene>/<trial>"
                )
            for t in fields[1:3]:
                for suffix in STATE_SUFFIXES:
                    t = t.removesuffix(suffix)
                if t and t != "None":
                    types.add(t)
    return sorted(types)


def make_holdout(release: str | os.PathLike, seed: int = 0) -> dict[str, Any]:
    """The held-out object sets of a release (see the module docstring); deterministic in ``seed``."""
    release = Path(release)
    manifest = read_manifest(release)
    splits = [s for s in release_splits(release, manifest) if s in QA_SPLITS]
    movable = set(movable_types(release, splits, manifest))
    types = [t for t in _object_types(release, splits, manifest) if t in movable]
    words = {t: type_words(t) for t in types}
    wanted = {t: [_plurals(_normalize(w)) for w in ws] for t, ws in words.items()}
    episodes: dict[str, dict[str, set[str]]] = {}  # split -> type -> episode ids mentioning it
    for split in splits:
        per_type: dict[str, set[str]] = {t: set() for t in types}
        for ep, text in _episode_summaries(release, split, manifest).items():
            grams = _grams(text)
            for t in types:
                if any(not forms.isdisjoint(grams) for forms in wanted[t]):
                    per_type[t].add(ep)
        episodes[split] = per_type
    n_eps = {t: sum(len(episodes[s][t]) for s in splits) for t in types}
    ranked = sorted((t for t in types if n_eps[t] > 0), key=lambda t: (-n_eps[t], t))
    candidates = ranked[N_SKIP : N_SKIP + N_CANDIDATES]
    if len(candidates) < N_SETS * SET_SIZE:
        raise ReleaseError(
            f"{release}: only {len(ranked)} movable object types are mentioned in summaries; "
            f"need at least {N_SKIP + N_SETS * SET_SIZE} for {N_SETS} held-out sets of {SET_SIZE}"
        )
    perm = np.random.default_rng(seed).permutation(len(candidates))
    sets = []
    for i in range(N_SETS):
        chosen = sorted(candidates[j] for j in perm[i * SET_SIZE : (i + 1) * SET_SIZE])
        set_words = sorted({w for t in chosen for w in words[t]})
        eps = {s: sorted(set().union(*(episodes[s][t] for t in chosen))) for s in splits}
        sets.append({"id": i, "types": chosen, "words": set_words, "episodes": eps})
    return {
        "version": HOLDOUT_VERSION,
        "seed": seed,
        "counted_on": splits,
        "movable": sorted(movable),
        "top_excluded": ranked[:N_SKIP],
        "candidates": candidates,
        "candidate_episodes": {t: n_eps[t] for t in candidates},
        "type_words": {t: words[t] for t in candidates},
        "sets": sets,
    }


def write_holdout(release: str | os.PathLike, seed: int = 0) -> dict[str, Any]:
    """Write ``<release>/holdout.json`` and return it."""
    holdout = make_holdout(release, seed)
    write_json(Path(release) / "holdout.json", holdout)
    return holdout
