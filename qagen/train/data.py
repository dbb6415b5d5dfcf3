"""Reading the release, drawing each epoch's examples, and collating them into batches.

An epoch visits every training episode once, in an order drawn from (seed, epoch), and
takes from each: one long summary, one short summary and ``questions_per_type`` questions
of each question type, drawn with a generator seeded by (seed, epoch, episode id) — so a
run is reproducible, and resuming at an epoch boundary replays exactly the same epochs.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import torch

from qagen.plumbing.fileio import read_json
from qagen.plumbing.schema import (
    CATEGORY,
    EITHER_OR_QTYPES,
    QA_SPLITS,
    QUESTION_QTYPES,
    SUMMARY_QTYPES,
    TEMPORAL_QTYPES,
    YES_NO_QTYPES,
)
from qagen.release import stats
from qagen.release.stats import read_manifest, shard_paths  # re-exported for the trainer's modules

COLUMNS = ("question_id", "split", "episode_id", "task_path", "qtype", "question", "answer")


def stable_int(*parts: object) -> int:
    """A 64-bit integer from the parts, the same on every machine and Python (unlike hash())."""
    h = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(h[:8], "little")


def rng_for(*parts: object) -> np.random.Generator:
    return np.random.default_rng(stable_int(*parts))


# ---------------------------------------------------------------- release


def read_split(release: str | Path, split: str) -> pd.DataFrame:
    """The rows of one split (the columns the trainer needs), in question_id order, read with the
    release's own readers (:mod:`qagen.release.stats`)."""
    manifest = read_manifest(release)
    paths = shard_paths(release, split, manifest)
    if not paths:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in COLUMNS})
    names = set(pq.read_schema(paths[0]).names)
    for extra in stats.annotation_paths(release, split, manifest)[:1]:  # the analysis columns, from 7.0
        names |= set(pq.read_schema(extra).names)
    for c in COLUMNS:
        if c not in names:
            raise ValueError(f"{paths[0]}: column {c!r} missing")
    df = stats.read_split(release, split, COLUMNS, manifest).to_pandas()
    return df.sort_values("question_id", kind="stable").reset_index(drop=True)


def read_extended(folder: str | Path, split: str) -> pd.DataFrame:
    """The rows of one split of an extended-config folder (``qagen build --config extended``'s
    ``<out>/extended``), as :func:`read_split`; a folder of another config, or a row of a type
    that is not an extended one, is an error naming the folder."""
    from qagen.corpus.extended import CONFIG, NAMES

    manifest = read_manifest(folder)
    if manifest.get("config") != CONFIG:
        raise ValueError(
            f"{Path(folder) / 'manifest.json'}: config {manifest.get('config')!r}, expected {CONFIG!r} "
            f"(--extended takes the folder `qagen build --config extended` writes)"
        )
    df = read_split(folder, split)
    unknown = sorted(set(df["qtype"]) - set(NAMES))
    if unknown:
        raise ValueError(f"{folder}/{split}: qtype {', '.join(unknown)} is not an extended type")
    return df


def sample_episodes(episode_ids, n: int | None, seed: int) -> list[str]:
    """``n`` episodes chosen by a seeded hash (not directory or id order), returned sorted."""
    ids = sorted(set(episode_ids))
    if n is None or n >= len(ids):
        return ids
    return sorted(sorted(ids, key=lambda e: stable_int(seed, "episodes", e))[:n])


def holdout_path(release: str | Path, holdout_file: str | Path | None = None) -> Path:
    return Path(holdout_file) if holdout_file else Path(release) / "holdout.json"


def read_holdout(release: str | Path, set_id: int, holdout_file: str | Path | None = None) -> dict:
    """One set of the holdout file (``<release>/holdout.json`` unless ``holdout_file``), episode
    lists as sets, plus the file's ``type_words`` (the words of every candidate type)."""
    path = holdout_path(release, holdout_file)
    if not path.exists():
        raise FileNotFoundError(f"{path}: holdout file not found (needed by --holdout-set)")
    data = read_json(path)
    sets = data.get("sets")
    if not isinstance(sets, list):
        raise ValueError(f"{path}: field 'sets' missing or not a list")
    for s in sets:
        if s.get("id") == set_id:
            eps = s.get("episodes")
            if not isinstance(eps, dict):
                raise ValueError(f"{path}: sets[id={set_id}].episodes missing")
            return {
                **s,
                "episodes": {k: set(v) for k, v in eps.items()},
                "type_words": data.get("type_words", {}),
            }
    raise ValueError(f"{path}: no holdout set with id {set_id}")


HELD_QA_QTYPES = {
    "keep": frozenset(QUESTION_QTYPES),
    "drop": frozenset(),
    "temporal": frozenset(TEMPORAL_QTYPES),
    "nontemporal": frozenset(YES_NO_QTYPES + EITHER_OR_QTYPES),
}


def held_qa_qtypes(qa: str) -> frozenset[str]:
    """The question types a held-out train episode keeps under ``--holdout-qa qa``."""
    if qa not in HELD_QA_QTYPES:
        raise ValueError(f"holdout_qa: {qa!r} is not one of {', '.join(HELD_QA_QTYPES)}")
    return HELD_QA_QTYPES[qa]


def apply_holdout(df: pd.DataFrame, held: set[str], qa: str) -> pd.DataFrame:
    """Drop every summary row of held-out train episodes and those of their question rows
    that ``qa`` does not keep (:func:`held_qa_qtypes`)."""
    drop = df["episode_id"].isin(held) & ~df["qtype"].isin(held_qa_qtypes(qa))
    return df[~drop].reset_index(drop=True)


# ---------------------------------------------------------------- examples


@dataclass(frozen=True)
class Example:
    question_id: str
    split: str
    episode_id: str
    task_path: str
    qtype: str
    question: str
    answer: str


def to_examples(df: pd.DataFrame) -> list[Example]:
    return [Example(*row) for row in df[list(COLUMNS)].itertuples(index=False, name=None)]


def group_by_episode(examples: list[Example]) -> dict[str, dict[str, list[Example]]]:
    """episode_id → qtype → examples (question_id order kept)."""
    out: dict[str, dict[str, list[Example]]] = {}
    for ex in examples:
        out.setdefault(ex.episode_id, {}).setdefault(ex.qtype, []).append(ex)
    return out


def epoch_examples(
    by_episode: dict[str, dict[str, list[Example]]],
    seed: int,
    epoch: int,
    questions_per_type: int = 1,
    per_qtype: dict[str, int] | None = None,
    extra_qtypes: tuple[str, ...] = (),
    extra_per_type: int = 0,
) -> list[Example]:
    """One epoch: episodes in a seeded order; from each, one of each summary and k of each question
    type (``per_qtype[qtype]`` where given, else ``questions_per_type``), then ``extra_per_type``
    of each of ``extra_qtypes`` (the extended types; drawn after the nine with the same generator,
    so the nine's draws do not depend on them)."""
    episodes = sorted(by_episode)
    order = rng_for(seed, "epoch", epoch).permutation(len(episodes))
    out: list[Example] = []
    for i in order:
        ep = episodes[i]
        rng = rng_for(seed, "epoch", epoch, ep)
        for qtype in (*SUMMARY_QTYPES, *QUESTION_QTYPES, *extra_qtypes):
            pool = by_episode[ep].get(qtype, [])
            k = questions_per_type if qtype in QUESTION_QTYPES else extra_per_type
            k = 1 if qtype in SUMMARY_QTYPES else k
            k = (per_qtype or {}).get(qtype, k)
            for j in rng.choice(len(pool), size=min(k, len(pool)), replace=False) if pool else ():
                out.append(pool[int(j)])
    return out


def batches(examples: list, batch_size: int) -> list[list]:
    return [examples[i : i + batch_size] for i in range(0, len(examples), batch_size)]


# ---------------------------------------------------------------- collation


@dataclass
class Batch:
    frames: torch.Tensor  # [E, T, C, H, W], one per distinct episode, left-padded in time
    # (symbolic_tokens: [E, L] word ids of the episode text, left-padded)
    frame_mask: torch.Tensor  # [E, T] long, 1 = real frame
    episode_index: torch.Tensor  # [B] which of the E episodes each example belongs to
    input_ids: torch.Tensor  # [B, L]
    attention_mask: torch.Tensor  # [B, L]
    labels: torch.Tensor | None  # [B, M], -100 where padded

    def to(self, device: str) -> Batch:
        return Batch(
            *(
                None if v is None else v.to(device)
                for v in (
                    self.frames,
                    self.frame_mask,
                    self.episode_index,
                    self.input_ids,
                    self.attention_mask,
                    self.labels,
                )
            )
        )


def collate(
    examples: list[Example],
    frames_of,
    tokenizer,
    max_question_len: int,
    max_answer_len: int,
    with_labels: bool = True,
) -> Batch:
    """Tensors for a list of examples; ``frames_of(example)`` gives its episode's ``[T, C, H, W]``.

    Frames are stored once per distinct episode (several examples share an episode) and
    left-padded, so the last frame always sits right before the question: T5's relative
    position buckets then see the same frame–text distances whatever the padding.
    """
    keys: dict[tuple[str, str], int] = {}
    feats: list = []
    index = []
    for ex in examples:
        key = (ex.split, ex.episode_id)
        if key not in keys:
            keys[key] = len(feats)
            feats.append(frames_of(ex))
        index.append(keys[key])
    if isinstance(feats[0], str):
        frames, mask = _token_frames(feats, tokenizer)
    else:
        frames, mask = _array_frames([np.asarray(f, dtype=np.float32) for f in feats], examples, index)
    enc = tokenizer(
        [ex.question for ex in examples],
        padding=True,
        truncation=True,
        max_length=max_question_len,
        return_tensors="pt",
    )
    labels = None
    if with_labels:
        lab = tokenizer(
            [ex.answer for ex in examples],
            padding=True,
            truncation=True,
            max_length=max_answer_len,
            return_tensors="pt",
        )
        labels = lab["input_ids"].masked_fill(lab["attention_mask"] == 0, -100)
    return Batch(
        frames, mask, torch.tensor(index, dtype=torch.long), enc["input_ids"], enc["attention_mask"], labels
    )


def _array_frames(feats: list[np.ndarray], examples: list[Example], index: list[int]):
    """``[E, T, C, H, W]`` float frames, left-padded in time, and their ``[E, T]`` mask."""
    t_max = max(f.shape[0] for f in feats)
    shape = feats[0].shape[1:]
    frames = torch.zeros((len(feats), t_max, *shape), dtype=torch.float32)
    mask = torch.zeros((len(feats), t_max), dtype=torch.long)
    for i, f in enumerate(feats):
        if f.shape[1:] != shape:
            raise ValueError(
                f"episode {examples[index.index(i)].episode_id}: frame shape {list(f.shape[1:])}, "
                f"batch has {list(shape)}"
            )
        frames[i, t_max - f.shape[0] :] = torch.from_numpy(f)
        mask[i, t_max - f.shape[0] :] = 1
    return frames, mask


def _token_frames(texts: list[str], tokenizer):
    """An episode text per episode (``symbolic_tokens``) → ``[E, L]`` word ids, left-padded like
    image frames (the text's end sits next to the question), without the eos token."""
    ids = [tokenizer(t, add_special_tokens=False)["input_ids"] or [tokenizer.unk_token_id] for t in texts]
    t_max = max(len(i) for i in ids)
    frames = torch.full((len(ids), t_max), tokenizer.pad_token_id, dtype=torch.long)
    mask = torch.zeros((len(ids), t_max), dtype=torch.long)
    for k, i in enumerate(ids):
        frames[k, t_max - len(i) :] = torch.tensor(i, dtype=torch.long)
        mask[k, t_max - len(i) :] = 1
    return frames, mask


def category(qtype: str) -> str:
    return CATEGORY.get(qtype, "?")


__all__ = [
    "QA_SPLITS",
    "Batch",
    "Example",
    "apply_holdout",
    "batches",
    "collate",
    "epoch_examples",
    "group_by_episode",
    "held_qa_qtypes",
    "holdout_path",
    "read_holdout",
    "read_extended",
    "read_manifest",
    "read_split",
    "rng_for",
    "sample_episodes",
    "stable_int",
    "to_examples",
]
