"""``qagen prompts``: a release's questions as text prompts for language models, each with the
episode it asks about written out as what the robot saw and did, plan step by plan step.

The episode text is made from the release alone, its episodes config (``episodes/<split>``, one row
per replay state), as perfect perception would report it:

- per plan step (the rows' ``high_idx``), the low actions taken, in order: a run of navigation
  actions is one ``walk (N moves)``; an interaction names its ``action_targets`` types
  (``pick up cloth``, ``put cloth into bathtub basin``, ``open cabinet``, ``turn on desk lamp``);
- per plan step, the types surely seen from its states (``seen_types``), in the order they came
  into view;
- one closing line of the episode's uncertain types: the union of its rows' ``uncertain_types``
  less every type surely seen at some state, which is the config's own rule for a type that may
  have been in view (no question asks about them).

Never the plan's text, its arguments (where a "go to" step goes is not said), the annotations or
any answer. A release made before the episodes config existed (generator < 5) has no such rows:
there ``--replay`` names the replay tables its episodes were replayed into, and the text comes from
their states (``visible_types``, the low actions' target ids); that variant's uncertain line lists
only the objects near the view, as the replay records them. Where the release has the config, the
replay is not read and the text is the config's. ``--blind`` writes the question alone.

Each prompt ends with its type's answer format (:data:`FORMATS`, by the kind of its answers) and
one worked example: a question of the same type from the release's train split and its answer,
from another episode, picked by a hash of the seed and the ids (the same on every machine).

One JSON object a line: ``question_id``, ``split``, ``episode_id``, ``qtype``, ``question``,
``choices`` (either/or), ``episode`` (the text, null when blind), ``frames`` (the episode's
frame names in state order, for a reader of ALFRED's images; null where the release names none),
``format`` and ``example`` (``question_id``, ``question``, ``answer``; null without a train split),
``prompt`` (instruction, episode, format, example and question, ready for a model), ``release``
(the release's fingerprint, :func:`release_fingerprint`: ``qagen score`` refuses predictions that
carry another) and, for an out-of-distribution question, ``column``: ood questions have no episode,
so each is asked beside one episode of the split, picked by a hash of its id (``qagen score`` keys
ood predictions by that column).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson
import pyarrow.parquet as pq

from qagen.plumbing.errors import DataError, UsageError
from qagen.plumbing.fileio import write_bytes
from qagen.plumbing.qtypes import SPECS
from qagen.plumbing.schema import OOD_SPLIT
from qagen.plumbing.text import ACTION_WORDS, object_type, words_of_type
from qagen.release.configs import with_release_types
from qagen.release.stats import read_manifest, read_split, release_splits
from qagen.sources.episode import NAV_ACTIONS
from qagen.sources.replay_tables import episodes_path, require_tables, states_path

COLUMN = {"valid_seen": "seen", "valid_unseen": "unseen", "train": "train"}
INSTRUCTION = "You are a household robot. Below is what you did and saw, plan step by plan step."
BLIND_INSTRUCTION = "You are a household robot. Answer the question about what you did."
# The answer format per kind of answers (qagen.plumbing.qtypes.Answers): scoring is exact match on
# the corpus's wording, so the prompt says what that wording is; the worked example shows it.
FORMATS = {
    "yes_no": 'Answer "yes" or "no".',
    "either_or": "Answer with one of the two options, word for word as the question says it.",
    "step": "Answer with one plan step, in the plain words of the example.",
    "summary": "Answer in one line, in the style of the example.",
    "count": "Answer with a number in digits.",
    "object": 'Answer with the object\'s name after "a" or "an", as in the example.',
}
STATE_COLUMNS = ["episode_id", "state_idx", "high_idx", "action", "action_targets", "seen_types",
                 "uncertain_types", "frame"]


def release_fingerprint(release: str | os.PathLike) -> str:
    """``sha256:<hex>`` of the release's ``manifest.json``: the manifest holds every shard's
    checksum, so two releases with one fingerprint hold the same rows."""
    path = Path(release) / "manifest.json"
    try:
        return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as e:
        raise DataError(f"{path}: unreadable ({e.strerror or e})") from e


@dataclass(frozen=True)
class StepView:
    """One plan step as perception reports it."""

    high_idx: int
    actions: tuple[str, ...]
    saw: tuple[str, ...]  # type words, in the order they came into view during the step


@dataclass(frozen=True)
class EpisodeView:
    episode_id: str
    steps: tuple[StepView, ...]
    near: tuple[str, ...]  # type words that may have been in view, never surely seen
    frames: tuple[str | None, ...] | None = None  # per state, where the release names them

    def text(self) -> str:
        lines = []
        for s in self.steps:
            line = f"step {s.high_idx}: {', '.join(s.actions) or 'stop'}"
            if s.saw:
                line += f"; saw {', '.join(s.saw)}"
            lines.append(line)
        if self.near:
            lines.append(f"nearly in view, not surely seen: {', '.join(self.near)}")
        return "\n".join(lines)


def _action_phrase(action: str, targets: list[str]) -> str:
    """An interaction with its target types (the object, then the receptacle it went into)."""
    verb = ACTION_WORDS.get(action, action)
    if not targets:
        return verb
    phrase = f"{verb} {words_of_type(targets[0])}"
    if len(targets) > 1:
        phrase += f" into {words_of_type(targets[1])}"
    return phrase


def has_episode_rows(release: str | os.PathLike, split: str, manifest: dict | None = None) -> bool:
    manifest = manifest if manifest is not None else read_manifest(release)
    return any(e.get("split") == split for e in manifest.get("episode_shards") or ())


def _release_states(release: str | os.PathLike, split: str, manifest: dict) -> dict[str, list]:
    """The split's rows of the episodes config (:data:`STATE_COLUMNS`), checksummed by the manifest."""
    out: dict[str, list] = {c: [] for c in STATE_COLUMNS}
    for e in sorted((e for e in manifest["episode_shards"] if e.get("split") == split),
                    key=lambda e: e["path"]):
        path = Path(release) / e["path"]
        try:
            t = pq.read_table(path, columns=STATE_COLUMNS).to_pydict()
        except (OSError, ValueError, KeyError) as err:  # ArrowInvalid is a ValueError
            raise DataError(f"{path}: episode rows unreadable ({err})") from err
        for c in STATE_COLUMNS:
            out[c] += t[c]
    return out


def _replay_targets(replay: str | os.PathLike, split: str) -> dict[str, dict[int, list[str]]]:
    """episode_id → low-action index → its target types (only ``low_actions`` is read), as the
    episodes config's ``action_targets`` are made."""
    path = episodes_path(replay, split)
    t = pq.read_table(path, columns=["episode_id", "status", "qa_view"]).to_pydict()
    out: dict[str, dict[int, list[str]]] = {}
    for ep, status, view in zip(t["episode_id"], t["status"], t["qa_view"], strict=True):
        if status != "ok" or view is None:
            continue
        try:
            lows = orjson.loads(view)["low_actions"]
            out[ep] = {int(a["idx"]): [object_type(a[k]) for k in ("object_id", "receptacle_object_id")
                                       if a.get(k)] for a in lows}
        except (KeyError, TypeError, ValueError) as e:
            raise DataError(f"{path}: episode {ep}: field 'low_actions' unreadable ({e})") from e
    return out


def _replay_states(replay: str | os.PathLike, split: str) -> dict[str, list]:
    """The replay tables' states as :data:`STATE_COLUMNS` (the variant of releases without an
    episodes config: uncertain types are the near objects' only, no frames)."""
    require_tables(replay, split)
    path = states_path(replay, split)
    cols = ["episode_id", "state_idx", "high_idx", "action", "visible_types", "near_objects"]
    names = pq.read_schema(path).names
    for c in cols[:5]:
        if c not in names:
            raise DataError(f"{path}: column {c!r} missing")
    d = pq.read_table(path, columns=[c for c in cols if c in names]).to_pydict()
    n = len(d["episode_id"])
    targets = _replay_targets(replay, split)
    near = d.get("near_objects") or [()] * n
    return {
        "episode_id": d["episode_id"], "state_idx": d["state_idx"], "high_idx": d["high_idx"],
        "action": d["action"], "seen_types": d["visible_types"], "frame": [None] * n,
        "action_targets": [targets.get(e, {}).get(int(k), []) for e, k in zip(d["episode_id"], d["state_idx"],
                                                                            strict=True)],
        "uncertain_types": [sorted({object_type(o) for o in near[i] or ()} - set(d["visible_types"][i] or ()))
                            for i in range(n)],
    }


def episode_views(release: str | os.PathLike | None, split: str, replay: str | os.PathLike | None = None,
                  manifest: dict | None = None) -> dict[str, EpisodeView]:
    """episode_id → :class:`EpisodeView` of every episode of the split: from the release's episodes
    config where it has one (``replay`` is then not read), else from the replay tables."""
    if release is not None:
        manifest = manifest if manifest is not None else read_manifest(release)
    if release is not None and has_episode_rows(release, split, manifest):
        d = _release_states(release, split, manifest)
    elif replay is not None:
        d = _replay_states(replay, split)
    else:
        raise UsageError(f"--replay: {release} has no episodes config for {split} (a release before "
                         "generator 5): the episode text is made from the replay tables (or pass --blind)")
    order = sorted(range(len(d["episode_id"])), key=lambda i: (d["episode_id"][i], d["state_idx"][i]))
    by_ep: dict[str, list[int]] = {}
    for i in order:
        by_ep.setdefault(d["episode_id"][i], []).append(i)
    return {ep: _view(ep, idx, d) for ep, idx in by_ep.items()}


def _walk(moves: int) -> str:
    return f"walk ({moves} move{'s' if moves > 1 else ''})"


def _view(ep: str, idx: list[int], d: dict[str, list]) -> EpisodeView:
    """One episode's states (rows ``idx`` of the columns ``d``, in state order) as plan steps."""
    steps: list[StepView] = []
    seen_ever: set[str] = set()
    maybe: set[str] = set()
    cur_hi: int | None = None
    acts: list[str] = []
    saw: dict[str, None] = {}
    moves = 0
    for i in idx:
        hi, action = int(d["high_idx"][i]), d["action"][i]
        if cur_hi is not None and hi != cur_hi:
            steps.append(StepView(cur_hi, tuple(acts + ([_walk(moves)] if moves else [])), tuple(saw)))
            acts, saw, moves = [], {}, 0
        cur_hi = hi
        for t in d["seen_types"][i] or ():
            saw.setdefault(words_of_type(t), None)
            seen_ever.add(t)
        maybe.update(d["uncertain_types"][i] or ())
        if action in NAV_ACTIONS:
            moves += 1
            continue
        if moves:
            acts.append(_walk(moves))
            moves = 0
        if action != "End":
            acts.append(_action_phrase(action, list(d["action_targets"][i] or ())))
    if cur_hi is not None:
        steps.append(StepView(cur_hi, tuple(acts + ([_walk(moves)] if moves else [])), tuple(saw)))
    near_words = tuple(sorted({words_of_type(t) for t in maybe - seen_ever}))
    frames = tuple(d["frame"][i] for i in idx)
    return EpisodeView(ep, tuple(steps), near_words, frames if any(frames) else None)


def _pick(split: str, question_id: str, episodes: list[str]) -> str:
    """The episode an ood question is asked beside: a hash of the id, the same on every machine."""
    h = int.from_bytes(hashlib.sha256(f"ood\x1f{split}\x1f{question_id}".encode()).digest()[:8], "little")
    return episodes[h % len(episodes)]


def _rank(seed: int, qtype: str, question_id: str) -> bytes:
    return hashlib.sha256(f"example\x1f{seed}\x1f{qtype}\x1f{question_id}".encode()).digest()


def _kind(qtype: str) -> str | None:
    return SPECS[qtype].answers if qtype in SPECS else None


def worked_examples(release: str | os.PathLike, qtypes: set[str], seed: int = 0,
                    manifest: dict | None = None) -> dict[str, list[dict[str, Any]]]:
    """qtype → up to two worked examples (``question_id``, ``episode_id``, ``question``,
    ``answer``) from the release's train split, each from another episode, best first: the rows
    whose hash of (seed, type, id) is lowest. A type train has no rows of (the ood types) takes
    the examples of the train types whose answers are of its kind. {} without a train split."""
    manifest = manifest if manifest is not None else read_manifest(release)
    if "train" not in release_splits(release, manifest):
        return {}
    t = read_split(release, "train", ["question_id", "episode_id", "qtype", "question", "answer"],
                   manifest).to_pydict()
    best: dict[str, list[tuple[bytes, int]]] = {}  # qtype → [(hash, row)] from distinct episodes
    eps = t["episode_id"]
    for i, (qid, qtype) in enumerate(zip(t["question_id"], t["qtype"], strict=True)):
        h, top = _rank(seed, qtype, qid), best.setdefault(qtype, [])
        if not top or h < top[0][0]:
            # a new best from the old best's episode leaves the second (another episode) standing
            top[:] = [(h, i)] + ([top[0]] if top and eps[top[0][1]] != eps[i] else top[1:2])
        elif eps[i] != eps[top[0][1]] and (len(top) < 2 or h < top[1][0]):
            top[1:] = [(h, i)]

    def row(i: int) -> dict[str, Any]:
        return {"question_id": t["question_id"][i], "episode_id": eps[i], "question": t["question"][i],
                "answer": t["answer"][i]}

    out = {q: [row(i) for _, i in top] for q, top in best.items() if q in qtypes}
    for q in sorted(qtypes - out.keys()):
        kind = _kind(q)
        pool = sorted({i for other, top in best.items() if kind is not None and _kind(other) == kind
                       for _, i in top}, key=lambda i: _rank(seed, q, t["question_id"][i]))
        chosen: list[int] = []
        for i in pool:
            if not chosen or eps[i] != eps[chosen[0]]:
                chosen.append(i)
            if len(chosen) == 2:
                break
        if chosen:
            out[q] = [row(i) for i in chosen]
    return out


def answer_format(qtype: str) -> str:
    """The answer-format line of a type's prompts (by the kind of its answers)."""
    return FORMATS.get(_kind(qtype) or "", "Answer in a few words, in the style of the example.")


def prompt(question: str, episode: str | None, fmt: str | None = None,
           example: dict[str, Any] | None = None) -> str:
    """Instruction, episode text (none when blind), answer format and worked example, question."""
    head = BLIND_INSTRUCTION if episode is None else f"{INSTRUCTION}\n\n{episode}"
    how = fmt or ""
    if example is not None:
        how += (" " if how else "") + ("An example, about another episode:\n"
                                       f"Question: {example['question']}\nAnswer: {example['answer']}")
    return f"{head}\n\n" + (f"{how}\n\n" if how else "") + f"Question: {question}\nAnswer:"


@with_release_types
def prompt_records(release: str | os.PathLike, replay: str | os.PathLike | None, split: str,
                   blind: bool = False, ood: bool = True, seed: int = 0) -> list[dict[str, Any]]:
    """One record per question of ``split`` (and, with ``ood``, per ood question, asked beside an
    episode of the split), in question_id order (ood last). The episode text comes from the
    release's episodes config, or from ``replay`` for a release without one (module doc)."""
    manifest = read_manifest(release)
    present = release_splits(release, manifest)
    if split not in present or split == OOD_SPLIT:
        has = ", ".join(s for s in present if s != OOD_SPLIT)
        raise UsageError(f"--split: {split!r} is no episode split of {release} (it has {has})")
    cols = ["question_id", "split", "episode_id", "qtype", "question", "choices"]
    rows = sorted(read_split(release, split, cols, manifest).to_pylist(), key=lambda r: r["question_id"])
    ood_rows = (read_split(release, OOD_SPLIT, cols, manifest).to_pylist() if ood and OOD_SPLIT in present
                else [])
    ood_rows.sort(key=lambda r: r["question_id"])
    views = {} if blind else episode_views(release, split, replay, manifest)
    missing = sorted({r["episode_id"] for r in rows} - views.keys()) if not blind else []
    if missing:
        source = (Path(release) / "episodes" / split if has_episode_rows(release, split, manifest)
                  else states_path(replay, split))
        raise DataError(f"{source}: no states for {len(missing)} episodes of {release}/{split}, e.g. "
                        f"{missing[0]} (a replay of another corpus?)")
    examples = worked_examples(release, {r["qtype"] for r in rows + ood_rows}, seed, manifest)
    fingerprint = release_fingerprint(release)
    out = [_record(r, split, None if blind else views[r["episode_id"]], examples, fingerprint) for r in rows]
    episodes = sorted({r["episode_id"] for r in rows})
    for r in ood_rows:
        ep = _pick(split, r["question_id"], episodes)
        rec = _record({**r, "episode_id": ep}, OOD_SPLIT, None if blind else views[ep], examples, fingerprint)
        rec["column"] = COLUMN.get(split, split)
        out.append(rec)
    return out


def _record(r: dict[str, Any], split: str, view: EpisodeView | None, examples: dict[str, list[dict]],
            fingerprint: str) -> dict[str, Any]:
    episode = None if view is None else view.text()
    example = next(({k: e[k] for k in ("question_id", "question", "answer")}
                    for e in examples.get(r["qtype"], ()) if e["episode_id"] != r["episode_id"]), None)
    fmt = answer_format(r["qtype"])
    return {"question_id": r["question_id"], "split": split, "episode_id": r["episode_id"],
            "qtype": r["qtype"], "question": r["question"], "choices": list(r["choices"] or ()),
            "episode": episode, "frames": None if view is None or view.frames is None else list(view.frames),
            "format": fmt, "example": example, "release": fingerprint,
            "prompt": prompt(r["question"], episode, fmt, example)}


def write_jsonl(path: str | os.PathLike, records: list[dict[str, Any]]) -> Path:
    """Records as JSON Lines (keys sorted: the same records, the same bytes), written atomically."""
    path = Path(path)
    write_bytes(path, b"".join(orjson.dumps(r, option=orjson.OPT_SORT_KEYS) + b"\n" for r in records))
    return path


def read_jsonl(path: str | os.PathLike) -> list[dict[str, Any]]:
    out = []
    for n, line in enumerate(Path(path).read_bytes().splitlines(), 1):
        if line.strip():
            try:
                out.append(orjson.loads(line))
            except orjson.JSONDecodeError as e:
                raise DataError(f"{path}: line {n}: not JSON ({e})") from e
    return out


__all__ = ["FORMATS", "EpisodeView", "StepView", "answer_format", "episode_views", "has_episode_rows",
           "prompt", "prompt_records", "read_jsonl", "release_fingerprint", "worked_examples", "write_jsonl"]
