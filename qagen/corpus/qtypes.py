"""How each question type's questions are drawn and checked: per type its generator, the check
``validate --replay`` applies to each of its rows, its evidence and the prior fit that weights its
positives.

A type's release facts (category, answer kind, what its rows name, its own cap, its evidence and
reader rules) are its record in :mod:`qagen.plumbing.qtypes`. Each module of
:mod:`qagen.corpus.questions` declares its types (``RECORDS``, made with
:func:`~qagen.corpus.questions.base.attach`: a generator's function name is its type's);
:data:`TABLE` holds them in the records' order and says at import when a record has no generator
or a generator no record.

A new type is one module (docs/extending.md, and ``tests/qagen/corpus/toy_qtype.py``): a
generator ``Context → list[QA]`` that makes its rows with ``ctx.qa(...)`` and raises
:class:`~qagen.corpus.questions.NoQuestion` with a reason when it has nothing to ask, a check
``(row, CheckContext) → problem | None``, an evidence rule and one :class:`QType` holding its
:class:`~qagen.plumbing.qtypes.QTypeSpec`; :func:`register` adds it (and :func:`registered` for as
long as a ``with`` block runs), after the other questions and before the summary prompts.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from qagen.corpus.questions.base import PriorFit, QType
from qagen.plumbing.qtypes import OWN_CAP, SPECS, Answers, add_spec, remove_spec, spec

from .questions import actions, objects, summary, temporal

# Questions per type and episode in a run that names no --max-per-type.
DEFAULT_MAX_PER_TYPE = 14


# In generation order, the records' (contract) order: each type draws from the episode's
# generator after the ones above it, and a question an earlier type asked is not asked again. The
# ood types have no generator: their questions are data (qagen/data/ood.json, :mod:`qagen.corpus.ood`).
TABLE: dict[str, QType] = {}


def _reorder() -> None:
    # in place, in the records' order (modules that imported TABLE hold this very dict)
    ranked = [TABLE[q] for q in SPECS if q in TABLE]
    TABLE.clear()
    TABLE.update((t.name, t) for t in ranked)


def _check_table() -> None:
    asked = tuple(q for q, s in SPECS.items() if not s.ood)
    if tuple(TABLE) != asked:
        missing = [q for q in asked if q not in TABLE]
        extra = [q for q in TABLE if q not in asked]
        raise RuntimeError(f"qagen.corpus.qtypes.TABLE and the records of qagen.plumbing.qtypes differ: "
                           f"no generator for {missing}, no record for {extra}")


for _t in (*objects.RECORDS, *actions.RECORDS, *temporal.RECORDS, *summary.RECORDS):
    TABLE[_t.name] = _t
_reorder()
_check_table()


def register(qtype: QType) -> None:
    """Make ``qtype`` a known question type, asked after the others of its kind (the questions
    before the summary prompts): its record joins :mod:`qagen.plumbing.qtypes` (so the schemas,
    validate, audit, stats, the card and the reference reader know it) and its generator
    :data:`TABLE` (so build asks it and ``validate --replay`` checks it)."""
    if qtype.spec.ood:
        raise ValueError(f"question type {qtype.name}: an ood type's questions are data "
                         "(qagen/data/ood.json), not a generator")
    if qtype.evidence is not None and qtype.spec.evidence is None:
        # its rows would carry evidence that validate has no rule to hold them to
        raise ValueError(f"question type {qtype.name}: it writes evidence, but its record names no rule "
                         "for validate to check it by (QTypeSpec.evidence)")
    add_spec(qtype.spec)
    TABLE[qtype.name] = qtype
    _reorder()


def unregister(name: str) -> None:
    """Forget a type :func:`register` added."""
    remove_spec(name)
    del TABLE[name]


@contextmanager
def registered(*qtypes: QType) -> Iterator[None]:
    """The ``qtypes`` known while the block runs (a test's toy type), forgotten after it."""
    done = []
    try:
        for q in qtypes:
            register(q)
            done.append(q.name)
        yield
    finally:
        for name in reversed(done):
            unregister(name)


def answers_of(qtype: str) -> str:
    """How a qtype's answers are balanced (its record's answer kind)."""
    return spec(qtype).answers


__all__ = ["DEFAULT_MAX_PER_TYPE", "OWN_CAP", "TABLE", "Answers", "PriorFit", "QType", "answers_of",
           "register", "registered", "unregister"]
