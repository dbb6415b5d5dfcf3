"""The sentences of a split a complex negative may quote: per room type, each human sentence that
names its step's object, with the episodes that wrote it and the step texts it describes. A
re-derivation gathers them a chunk of episodes at a time (:func:`chunk_sentences`) and merges the
chunks' (:func:`merge_sentences`)."""

from __future__ import annotations

from qagen.corpus.load import SplitEpisodes
from qagen.corpus.questions.actions import names_step


def split_sentences(se: SplitEpisodes) -> dict[int, dict[str, tuple[set[str], set[str]]]]:
    """room type → sentence → (episode ids that wrote it, step texts it describes), over a
    split's usable episodes, of the sentences that name their step's object (the sentences
    :func:`qagen.corpus.questions.actions.room_pools` draws complex negatives from)."""
    out: dict[int, dict[str, tuple[set[str], set[str]]]] = {}
    merge_sentences(out, chunk_sentences(se))
    return out


def chunk_sentences(se: SplitEpisodes) -> dict[int, dict[str, tuple[set[str], set[str]]]]:
    """:func:`split_sentences` of some of a split's episodes (a chunk's), to be merged
    (:func:`merge_sentences`)."""
    out: dict[int, dict[str, tuple[set[str], set[str]]]] = {}
    for u in se.usable:
        f = u.facts
        room = out.setdefault(u.visibility.room, {})
        for sents in f.aligned.values():
            for step, s in zip(f.steps, sents, strict=True):
                if not names_step(s, step):
                    continue
                e, t = room.setdefault(s, (set(), set()))
                e.add(f.episode_id)
                t.add(step.text)
    return out


def merge_sentences(into: dict, part: dict) -> None:
    """:func:`split_sentences` of some episodes added to ``into`` (that of others)."""
    for r, sents in part.items():
        room = into.setdefault(r, {})
        for s, (e, t) in sents.items():
            have = room.get(s)
            if have is None:
                room[s] = (e, t)
            else:
                have[0].update(e)
                have[1].update(t)


__all__ = ["chunk_sentences", "merge_sentences", "split_sentences"]
