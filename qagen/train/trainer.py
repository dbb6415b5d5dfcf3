"""``qagen train``: fit the bridge + T5 on a release's train split, one checkpoint per epoch."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from qagen.plumbing import progress
from qagen.plumbing.fileio import write_json
from qagen.plumbing.schema import QUESTION_QTYPES

from .checkpoint import check_resumable, load_checkpoint, resolve, save_checkpoint
from .config import TrainConfig
from .data import (
    Example,
    apply_holdout,
    batches,
    collate,
    epoch_examples,
    group_by_episode,
    held_qa_qtypes,
    read_extended,
    read_holdout,
    read_split,
    rng_for,
    sample_episodes,
    stable_int,
    to_examples,
)
from .features import FeatureMissing, FeatureSource, features_from_description, make_features
from .model import FrameT5, build_t5, is_config_model, tie_encoder_qk
from .online import OnlineQuestions
from .tokenizer import build_word_tokenizer, load_tokenizer

GRAD_CLIP = 1.0  # long-summary targets make early gradients spiky; clipping keeps Adam stable


def lr_at(cfg: TrainConfig, step: int) -> float:
    """The learning rate of optimizer step ``step`` (0-based, counted over the whole run)."""
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    return cfg.lr


def length_grouped(examples: list[Example], run: int, length: Callable[[Example], int]) -> list[Example]:
    """Each run of ``run`` consecutive examples ordered by ``length`` (stable): the batches cut
    from it then hold episodes of similar lengths."""
    out: list[Example] = []
    for i in range(0, len(examples), run):
        out += sorted(examples[i : i + run], key=length)
    return out


def held_train_episodes(cfg: TrainConfig) -> set[str]:
    """The train episodes whose summaries the run's holdout set removes (empty without one)."""
    if cfg.holdout_set is None:
        return set()
    return read_holdout(cfg.release, cfg.holdout_set, cfg.holdout_file)["episodes"].get("train", set())


def train_examples(cfg: TrainConfig) -> tuple[list[Example], dict[str, Any]]:
    """The train rows this run may use: sampled episodes, minus the holdout's summary rows."""
    df = read_split(cfg.release, "train")
    if df.empty:
        raise ValueError(f"{cfg.release}: the train split has no rows")
    keep = set(sample_episodes(df["episode_id"], cfg.max_episodes, cfg.seed))
    df = df[df["episode_id"].isin(keep)]
    if cfg.train_qtypes is not None:
        df = df[df["qtype"].isin(cfg.train_qtypes)]
    info: dict[str, Any] = {"episodes": len(keep)}
    if cfg.holdout_set is not None:
        held = held_train_episodes(cfg)
        df = apply_holdout(df, held, cfg.holdout_qa)
        info["holdout_train_episodes"] = len(held & keep)
    examples = to_examples(df)
    if cfg.extended:
        ext = read_extended(cfg.extended, "train")
        ext = ext[ext["episode_id"].isin(keep)]
        info["extended_rows"] = len(ext)
        examples += to_examples(ext)
    return examples, info


def extended_qtypes(cfg: TrainConfig) -> tuple[str, ...]:
    """The extended types a run draws from, in their records' order (none without --extended)."""
    if not cfg.extended:
        return ()
    from qagen.corpus.extended import NAMES

    return NAMES


def check_features(src: FeatureSource, examples: list[Example]) -> tuple[list[Example], list[dict[str, str]]]:
    """Keep examples whose episode has features; the others' episodes are listed with the reason."""
    bad: dict[tuple[str, str], str] = {}
    seen: set[tuple[str, str]] = set()
    for ex in examples:
        key = (ex.split, ex.episode_id)
        if key in seen:
            continue
        seen.add(key)
        try:
            src.check(ex.split, ex.episode_id, ex.task_path)
        except FeatureMissing as e:
            bad[key] = str(e)
    kept = [ex for ex in examples if (ex.split, ex.episode_id) not in bad]
    return kept, [{"split": s, "episode_id": e, "reason": r} for (s, e), r in sorted(bad.items())]


def _tokenizer_texts(examples: list[Example]):
    for ex in examples:
        yield ex.question
        yield ex.answer


def _online_pool(
    by_episode, online, seed: int, epoch: int, held: set[str], held_qtypes: frozenset[str]
) -> dict[str, dict[str, list[Example]]]:
    """The shards' summaries (the holdout already removed) plus this epoch's freshly generated
    questions, per episode; a held-out episode gets only the question types its arm keeps."""
    out = {}
    for ep, d in by_episode.items():
        fresh = online.questions(ep, seed, epoch)
        if ep in held:
            fresh = {q: v for q, v in fresh.items() if q in held_qtypes}
        # the shards' summaries and extended rows stay; the nine types come fresh
        out[ep] = {**{q: v for q, v in d.items() if q not in QUESTION_QTYPES}, **fresh}
    return out


def _features(cfg: TrainConfig, ck, examples: list[Example]):
    """(feature source, the examples whose episode has features, the skipped episodes)."""
    episodes = sorted({(ex.episode_id, ex.task_path) for ex in examples})
    src = features_from_description(ck.features, cfg) if ck else make_features(cfg, episodes)
    examples, skipped = check_features(src, examples)
    if not examples:
        raise ValueError(
            f"no train episode has features ({len(skipped)} skipped; first: "
            f"{skipped[0]['reason'] if skipped else '-'})"
        )
    return src, examples, skipped


def _new_model(cfg: TrainConfig, src: FeatureSource, examples: list[Example]):
    """(tokenizer, model) of a fresh run, the T5 initialised from the run's seed."""
    texts = _tokenizer_texts(examples)
    if src.tokens:  # the episode texts' words (types never asked about still get an id)
        episodes = sorted({(ex.episode_id, ex.task_path) for ex in examples})
        texts = (*texts, *(src.frames("train", ep, tp) for ep, tp in episodes))
    if is_config_model(cfg.model):
        tokenizer = build_word_tokenizer(texts, cfg.min_word_count)
    else:
        tokenizer = load_tokenizer(cfg.model)
    torch.manual_seed(stable_int(cfg.seed, "init") % 2**63)
    t5 = build_t5(cfg.model, len(tokenizer), cfg.model_shape)
    if cfg.tied_qk_init:
        tie_encoder_qk(t5, cfg.tied_qk_init)
    if len(tokenizer) > t5.config.vocab_size:
        raise ValueError(f"{cfg.model}: tokenizer has {len(tokenizer)} tokens, model {t5.config.vocab_size}")
    frame_input = "tokens" if src.tokens else "bridge"
    return tokenizer, FrameT5(t5, src.shape, cfg.bridge_channels, frame_input, cfg.match_loss > 0)


def _optimizer(cfg: TrainConfig, model: FrameT5, ck) -> torch.optim.Optimizer:
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    if ck and ck.optimizer_state:
        optimizer.load_state_dict(ck.optimizer_state)
        for g in optimizer.param_groups:  # a resumed run may change the learning rate
            g["lr"] = cfg.lr
    return optimizer


def _question_pool(cfg: TrainConfig, examples: list[Example], skipped: list[dict[str, str]]):
    """(the examples per episode, the online question source or None); episodes the online
    source cannot use join ``skipped``."""
    by_episode = group_by_episode(examples)
    online = None
    if cfg.questions == "online":
        online = OnlineQuestions(cfg.release, cfg.replay, set(by_episode))
        for ep in online.missing:
            by_episode.pop(ep)
            skipped.append(
                {"split": "train", "episode_id": ep, "reason": "online: not usable in the replay folder"}
            )
    return by_episode, online


def _epoch_order(cfg: TrainConfig, by_episode, online, epoch: int, frame_len) -> list[Example]:
    """The epoch's examples in training order: drawn per episode, then (shuffle_examples)
    shuffled across episodes and length-grouped."""
    pool = by_episode
    if online is not None:
        held, held_qtypes = held_train_episodes(cfg), held_qa_qtypes(cfg.holdout_qa)
        pool = _online_pool(by_episode, online, cfg.seed, epoch, held, held_qtypes)
    exs = epoch_examples(
        pool, cfg.seed, epoch, cfg.questions_per_type, cfg.questions_per_qtype,
        extended_qtypes(cfg), cfg.extended_per_type,
    )  # fmt: skip
    if cfg.shuffle_examples:
        exs = [exs[i] for i in rng_for(cfg.seed, "shuffle", epoch).permutation(len(exs))]
        if cfg.length_group_batches > 1:
            exs = length_grouped(exs, cfg.batch_size * cfg.length_group_batches, frame_len)
    return exs


def _run_epoch(
    cfg, model, optimizer, tokenizer, frames_of, exs, epoch: int, step: int
) -> tuple[float, int, int]:
    """One pass over ``exs``: (mean loss per example, examples, optimizer steps)."""
    total, count, n_steps = 0.0, 0, 0
    chunks = batches(exs, cfg.batch_size)
    # a bar on a terminal; into a log, one line when the epoch ends (not one per batch)
    with progress.bar(len(chunks), f"epoch {epoch}/{cfg.epochs}", "batches", enabled=cfg.progress) as bar:
        for chunk in chunks:
            batch = collate(chunk, frames_of, tokenizer, cfg.max_question_len, cfg.max_answer_len)
            loss = model(batch.to(cfg.device))
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), GRAD_CLIP)
            for g in optimizer.param_groups:
                g["lr"] = lr_at(cfg, step + n_steps)
            optimizer.step()
            n_steps += 1
            total += loss.item() * len(chunk)
            count += len(chunk)
            bar.update()
            bar.set_postfix(loss=f"{total / count:.4f}")
    return total / max(count, 1), count, n_steps


def train(
    cfg: TrainConfig, resume: bool = False, on_epoch: Callable[[int, Path], None] | None = None
) -> dict[str, Any]:
    """Train ``cfg``; ``on_epoch(epoch, checkpoint)`` runs after each epoch's checkpoint is saved
    (before older ones are pruned by the next save): learning curves evaluate it there."""
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    out = Path(cfg.out)
    ck = None
    if resume:
        ck = load_checkpoint(resolve(out), with_optimizer=True)
        check_resumable(ck.config, cfg)
    examples, info = train_examples(cfg)
    src, examples, skipped = _features(cfg, ck, examples)
    tokenizer, model = (ck.tokenizer, ck.model) if ck else _new_model(cfg, src, examples)
    model.match_weight = cfg.match_loss
    model.to(cfg.device)
    optimizer = _optimizer(cfg, model, ck)
    history = list(ck.history) if ck else []
    by_episode, online = _question_pool(cfg, examples, skipped)
    write_json(out / "config.json", cfg.to_dict())
    write_json(out / "skipped.json", skipped)
    frames_of = lambda ex: src.frames(ex.split, ex.episode_id, ex.task_path)  # noqa: E731
    lengths: dict[tuple[str, str], int] = {}

    def frame_len(ex: Example) -> int:
        key = (ex.split, ex.episode_id)
        if key not in lengths:
            f = frames_of(ex)
            lengths[key] = len(f.split()) if isinstance(f, str) else len(f)
        return lengths[key]

    path = ck.path if ck else None
    step = sum(h.get("steps", -(-h["examples"] // cfg.batch_size)) for h in history)
    for epoch in range((ck.epoch if ck else 0) + 1, cfg.epochs + 1):
        # Seeded per epoch (dropout), so resuming at an epoch boundary repeats the same run.
        torch.manual_seed(stable_int(cfg.seed, "torch", epoch) % 2**63)
        model.train()
        exs = _epoch_order(cfg, by_episode, online, epoch, frame_len)
        loss, count, n_steps = _run_epoch(cfg, model, optimizer, tokenizer, frames_of, exs, epoch, step)
        step += n_steps
        history.append({"epoch": epoch, "examples": count, "steps": n_steps, "loss": loss})
        path = save_checkpoint(out, model, optimizer, cfg, tokenizer, src.describe(), epoch, history)
        if on_epoch is not None:
            on_epoch(epoch, path)
    write_json(out / "history.json", history)
    return {
        **info,
        "checkpoint": str(path) if path else None,
        "history": history,
        "skipped": len(skipped),
        "examples_per_epoch": history[-1]["examples"] if history else 0,
    }
