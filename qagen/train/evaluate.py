"""``qagen eval``: predictions for valid_seen / valid_unseen / ood, scored as the paper's Table 1.

The scores are ``qagen score``'s over the predictions written (:func:`qagen.evaluate.score.score`):
a run's ``predictions/*.parquet`` given to ``qagen score`` give the same numbers.

Columns: ``seen`` = valid_seen, ``unseen`` = valid_unseen, ``train`` = train. Out-of-distribution
rows have no episode; each is asked about one episode of valid_seen (``seen`` column) and one
of valid_unseen (``unseen``), picked by a hash of the question id, so the frames are real
but say nothing about the (always "no") answer.

Zero-shot protocol: with a holdout set (the checkpoint's, or ``holdout_set``), the report
adds, for the held-out valid episodes next to the other episodes, long-summary exact match,
ROUGE/BLEU, and object recall: of the held-out types a reference long summary names, the share
the generated one names too (and the same for the other candidate types, the yardstick of
naming objects at all). ``with_held_out`` scores every held-out episode of the set besides the
``max_episodes`` sample. Which QA rows of the held-out train episodes were trained is the
checkpoint's ``holdout_qa`` (keep / drop / temporal / nontemporal): the paper's transfer
result compares those runs.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pyarrow as pa
import torch

from qagen.evaluate.score import score as score_release
from qagen.evaluate.score_report import tables_markdown
from qagen.plumbing import progress as prog
from qagen.plumbing.fileio import write_bytes, write_json, write_parquet
from qagen.plumbing.schema import CATEGORY, OOD_SPLIT, SUMMARY_QTYPES
from qagen.plumbing.text import type_words

from .checkpoint import load_checkpoint
from .data import (
    HELD_QA_QTYPES,
    Example,
    batches,
    collate,
    held_qa_qtypes,
    read_holdout,
    read_split,
    sample_episodes,
    stable_int,
    to_examples,
)
from .features import FeatureSource, features_from_description
from .metrics import exact_match, object_recall, pct, score_group
from .tokenizer import detokenize
from .trainer import check_features

COLUMN = {"valid_seen": "seen", "valid_unseen": "unseen", "train": "train"}
QA_MAX_NEW_TOKENS = 32  # question answers are a few words; summaries get the config's max_answer_len

PRED_SCHEMA = pa.schema(
    [
        ("question_id", pa.string()),
        ("split", pa.string()),
        ("column", pa.string()),
        ("episode_id", pa.string()),
        ("qtype", pa.string()),
        ("category", pa.string()),
        ("question", pa.string()),
        ("answer", pa.string()),
        ("prediction", pa.string()),
        ("correct", pa.bool_()),
    ]
)


def _eval_examples(release, split: str, src: FeatureSource, max_episodes, seed: int, qtypes, extra=()):
    """The rows of a seeded sample of ``max_episodes`` episodes, plus every episode in ``extra``."""
    df = read_split(release, split)
    if qtypes:
        df = df[df["qtype"].isin(qtypes)]
    keep = set(sample_episodes(df["episode_id"], max_episodes, seed)) | set(extra)
    exs = to_examples(df[df["episode_id"].isin(keep)])
    return check_features(src, exs)


def _pair_ood(ood: list[Example], pool: list[Example], split: str) -> list[Example]:
    episodes = sorted({(ex.episode_id, ex.task_path) for ex in pool})
    if not episodes:
        return []
    out = []
    for ex in ood:
        ep, tp = episodes[stable_int("ood", split, ex.question_id) % len(episodes)]
        out.append(dataclasses.replace(ex, split=split, episode_id=ep, task_path=tp))
    return out


def predict(
    model,
    tokenizer,
    src: FeatureSource,
    examples: list[Example],
    cfg,
    batch_size: int,
    progress: bool,
    desc: str,
) -> list[str]:
    """Greedy answers, in the order of ``examples``; batches group one qtype (similar lengths)."""
    order = sorted(
        range(len(examples)),
        key=lambda i: (examples[i].qtype, examples[i].episode_id, examples[i].question_id),
    )
    preds: list[str] = [""] * len(examples)
    frames_of = lambda ex: src.frames(ex.split, ex.episode_id, ex.task_path)  # noqa: E731
    chunks = []
    for chunk in batches(order, batch_size):
        # split a chunk where the qtype changes, so short answers never wait for a summary
        cur: list[int] = []
        for i in chunk:
            if cur and examples[i].qtype != examples[cur[0]].qtype:
                chunks.append(cur)
                cur = []
            cur.append(i)
        chunks.append(cur)
    model.eval()
    for idx in prog.iterate(chunks, desc, "batches", enabled=progress):
        exs = [examples[i] for i in idx]
        batch = collate(
            exs, frames_of, tokenizer, cfg.max_question_len, cfg.max_answer_len, with_labels=False
        ).to(cfg.device)
        n_new = (
            cfg.max_answer_len
            if exs[0].qtype in SUMMARY_QTYPES
            else min(QA_MAX_NEW_TOKENS, cfg.max_answer_len)
        )
        out = model.generate(batch, n_new)
        for i, text in zip(idx, tokenizer.batch_decode(out, skip_special_tokens=True), strict=True):
            preds[i] = detokenize(text)
    return preds


def write_and_score(rows: list[dict[str, Any]], out: Path, release, splits) -> dict[str, Any]:
    """Sort the prediction rows, write ``<out>/predictions/<split>.parquet``, and score them with
    ``qagen score`` against ``release`` (the splits of ``splits`` that have rows, in that order)."""
    rows.sort(key=lambda r: (r["split"], r["column"], r["question_id"]))
    for split in sorted({r["split"] for r in rows}):
        part = [r for r in rows if r["split"] == split]
        table = pa.Table.from_pylist(part, schema=PRED_SCHEMA)
        write_parquet(out / "predictions" / f"{split}.parquet", table)
    return score_release(
        release,
        [{k: r[k] for k in ("question_id", "prediction", "column")} for r in rows],
        splits=[s for s in splits if any(r["split"] == s for r in rows)],
    )


def _pools(cfg, src: FeatureSource, splits, max_episodes, qtypes, held: dict):
    """The examples scored per key (a split, or ``ood:<valid split>`` for the out-of-distribution
    questions paired with that split's episodes), and the episodes skipped for want of features;
    ``held``: per split, the held-out episodes scored besides the sample."""
    skipped: list[dict[str, str]] = []
    pools: dict[str, list[Example]] = {}
    for split in [s for s in splits if s != OOD_SPLIT]:
        extra = held.get(split, ())
        exs, bad = _eval_examples(cfg.release, split, src, max_episodes, cfg.seed, qtypes, extra)
        pools[split], skipped = exs, skipped + bad
    if OOD_SPLIT in splits:
        ood = to_examples(read_split(cfg.release, OOD_SPLIT))
        for vsplit in ("valid_seen", "valid_unseen"):
            pool = pools.get(vsplit)
            if pool is None:
                pool, _ = _eval_examples(cfg.release, vsplit, src, max_episodes, cfg.seed, qtypes)
            pools[f"{OOD_SPLIT}:{vsplit}"] = _pair_ood(ood, pool, vsplit)
    return pools, skipped


def _prediction_rows(model, tokenizer, src: FeatureSource, cfg, pools: dict,
                     batch_size: int, progress: bool):
    """One row per scored question: what it asked, its answer, the model's prediction, correct."""
    rows: list[dict[str, Any]] = []
    for key, exs in pools.items():
        split = OOD_SPLIT if key.startswith(OOD_SPLIT) else key
        column = COLUMN[key.split(":")[-1]]
        preds = predict(
            model,
            tokenizer=tokenizer,
            src=src,
            examples=exs,
            cfg=cfg,
            batch_size=batch_size,
            progress=progress,
            desc=f"eval {key}",
        )
        for ex, p in zip(exs, preds, strict=True):
            rows.append(
                {
                    "question_id": ex.question_id,
                    "split": split,
                    "column": column,
                    "episode_id": ex.episode_id,
                    "qtype": ex.qtype,
                    "category": CATEGORY.get(ex.qtype, "?"),
                    "question": ex.question,
                    "answer": ex.answer,
                    "prediction": p,
                }
            )
    for r in rows:
        r["correct"] = exact_match(r["prediction"], r["answer"])
    return rows


def evaluate(
    checkpoint: str | Path,
    out: str | Path,
    release: str | None = None,
    replay: str | None = None,
    features_dir: str | None = None,
    splits=("valid_seen", "valid_unseen", OOD_SPLIT),
    max_episodes: int | None = None,
    qtypes=None,
    batch_size: int = 64,
    holdout_set: int | None = None,
    holdout_file: str | None = None,
    with_held_out: bool = False,
    threads: int | None = None,
    progress: bool = True,
    extended: bool = True,
    extended_qtypes=None,
) -> dict[str, Any]:
    """Predict and score (see the module doc). A run trained with ``--extended`` is scored on that
    folder's rows too, of the same episodes (``extended``: False skips them; ``extended_qtypes``:
    only those types), in ``report["extended"]`` and ``<out>/extended/predictions/``."""
    if threads:
        torch.set_num_threads(threads)
    ck = load_checkpoint(checkpoint)
    cfg = ck.config
    cfg = dataclasses.replace(
        cfg,
        release=release or cfg.release,
        replay=replay or cfg.replay,
        features_dir=features_dir or cfg.features_dir,
        holdout_file=holdout_file or cfg.holdout_file,
        progress=progress,
    )
    hs = holdout_set if holdout_set is not None else cfg.holdout_set
    holdout = read_holdout(cfg.release, hs, cfg.holdout_file) if hs is not None else None
    if with_held_out and holdout is None:
        raise ValueError("with_held_out needs a holdout set (the checkpoint's or holdout_set)")
    src = features_from_description(ck.features, cfg)
    model = ck.model.to(cfg.device)
    out = Path(out)
    held = holdout["episodes"] if with_held_out else {}
    pools, skipped = _pools(cfg, src, splits, max_episodes, qtypes, held)
    rows = _prediction_rows(model, ck.tokenizer, src, cfg, pools, batch_size, progress)
    # the numbers are `qagen score`'s over these predictions: the answers are joined from the release
    scored = write_and_score(rows, out, cfg.release, splits)
    report: dict[str, Any] = {
        "checkpoint": str(ck.path),
        "epoch": ck.epoch,
        "features": cfg.features,
        "model": cfg.model,
        "release": cfg.release,
        "max_episodes": max_episodes,
        "skipped": skipped,
        **{k: scored[k] for k in ("coverage", "scores", "ood", "error_overlap", "baselines", "subsets")},
    }
    if holdout is not None:
        # "reference": trained without a holdout (the held-out summaries included); None: another set
        trained = cfg.holdout_qa if cfg.holdout_set == hs else None
        if cfg.holdout_set is None:
            trained = "reference"
        report["zero_shot"] = zero_shot(rows, holdout, trained)
    if cfg.extended and extended:
        ext_splits = [s for s in splits if s != OOD_SPLIT]
        report["extended"] = evaluate_extended(
            model, ck.tokenizer, src, cfg, {s: pools[s] for s in ext_splits}, out / "extended",
            sampled=max_episodes is not None, qtypes=extended_qtypes, batch_size=batch_size,
            progress=progress,
        )  # fmt: skip
    write_json(out / "metrics.json", report)
    write_bytes(out / "metrics.md", render_markdown(report).encode())
    return report


def evaluate_extended(
    model, tokenizer, src: FeatureSource, cfg, pools: dict[str, list[Example]], out: Path,
    sampled: bool, qtypes=None, batch_size: int = 64, progress: bool = False,
) -> dict[str, Any]:
    """The extended folder's rows of each split (of the episodes in ``pools[split]`` where the
    evaluation ``sampled`` episodes, else every one), predicted and scored by ``qagen score`` on
    that folder: per type exact match (a count is right only as the same number), per category."""
    from qagen.plumbing.qtypes import spec
    from qagen.release.configs import release_types

    from .data import read_extended

    rows: list[dict[str, Any]] = []
    skipped: list[dict[str, str]] = []
    with release_types(cfg.extended):
        for split, pool in pools.items():
            df = read_extended(cfg.extended, split)
            if qtypes:
                df = df[df["qtype"].isin(qtypes)]
            if sampled:
                df = df[df["episode_id"].isin({ex.episode_id for ex in pool})]
            exs, bad = check_features(src, to_examples(df))
            skipped += bad
            preds = predict(model, tokenizer, src, exs, cfg, batch_size, progress, f"eval extended {split}")
            for ex, p in zip(exs, preds, strict=True):
                rows.append({
                    "question_id": ex.question_id, "split": split, "column": COLUMN[split],
                    "episode_id": ex.episode_id, "qtype": ex.qtype, "category": spec(ex.qtype).category,
                    "question": ex.question, "answer": ex.answer, "prediction": p,
                    "correct": exact_match(p, ex.answer),
                })  # fmt: skip
        scored = write_and_score(rows, out, cfg.extended, pools)
    return {
        "folder": str(cfg.extended),
        "skipped": skipped,
        **{k: scored[k] for k in ("coverage", "scores", "ood", "error_overlap", "baselines")},
    }


def zero_shot(rows: list[dict[str, Any]], holdout: dict[str, Any], holdout_qa: str | None) -> dict[str, Any]:
    """Per column, on the held-out valid episodes and on the others: long-summary metrics
    (exact match, ROUGE, BLEU) and object recall of the held-out types and of the other
    candidate types; on the held-out episodes also QA accuracy per category."""
    types = list(holdout.get("types", []))
    words = holdout.get("type_words", {})
    held_words = {t: words.get(t) or type_words(t) for t in types}
    other_words = {t: w for t, w in words.items() if t not in held_words}
    out: dict[str, Any] = {
        "set": holdout.get("id"),
        "types": types,
        "words": holdout.get("words", []),
        "trained_qa_of_held_out": holdout_qa,
        "held_qa_qtypes": sorted(held_qa_qtypes(holdout_qa)) if holdout_qa in HELD_QA_QTYPES else None,
    }
    for split, column in (("valid_seen", "seen"), ("valid_unseen", "unseen")):
        held = holdout["episodes"].get(split, set())
        part = [r for r in rows if r["split"] == split]
        for name, sel in (
            ("held_out", [r for r in part if r["episode_id"] in held]),
            ("other", [r for r in part if r["episode_id"] not in held]),
        ):
            ls = [r for r in sel if r["qtype"] == "long_summary"]
            preds, refs = [r["prediction"] for r in ls], [r["answer"] for r in ls]
            m = score_group(preds, refs, "long_summary")
            m["held_out_recall"] = object_recall(preds, refs, held_words)
            m["other_types_recall"] = object_recall(preds, refs, other_words)
            if name == "held_out":  # did the arm learn the questions it kept?
                qa: dict[str, list[bool]] = {}
                for r in sel:
                    if r["qtype"] not in SUMMARY_QTYPES:
                        qa.setdefault(r["category"], []).append(r["correct"])
                m["qa"] = {c: {"n": len(v), "accuracy": sum(v) / len(v)} for c, v in sorted(qa.items())}
            out.setdefault(column, {})[name] = m
    return out


def render_markdown(report: dict[str, Any]) -> str:
    head = (
        f"Checkpoint `{report['checkpoint']}` (epoch {report['epoch']}, features {report['features']}, "
        f"model {report['model']})\n\n"
    )
    text = head + tables_markdown(report, report.get("baselines"))
    zs = report.get("zero_shot")
    if zs:
        text += (
            f"\n**Zero-shot long summaries** (holdout set {zs['set']}: {', '.join(zs['types'])}; QA rows of "
            f"held-out train episodes: {zs['trained_qa_of_held_out'] or 'unknown'})\n\n"
            "| column | episodes | n | exact match % | held-out recall % (n) | other-types recall % (n) "
            "| ROUGE-L | BLEU |\n|---|---|---:|---:|---:|---:|---:|---:|\n"
        )
        for c in ("seen", "unseen"):
            for name in ("held_out", "other"):
                m = zs[c][name]
                hr, orc = m["held_out_recall"], m["other_types_recall"]
                text += (
                    f"| {c} | {name} | {m['n']} | {pct(m, 'accuracy')} | "
                    f"{pct(hr, 'recall')} ({hr['n']}) | {pct(orc, 'recall')} ({orc['n']}) | "
                    f"{pct(m, 'rougeL')} | {pct(m, 'bleu')} |\n"
                )
    ext = report.get("extended")
    if ext:
        text += f"\n**Extended types** (`{ext['folder']}`)\n\n" + tables_markdown(ext, ext.get("baselines"))
    if report["skipped"]:
        text += f"\n{len(report['skipped'])} episodes skipped (no features); see metrics.json.\n"
    return text
