"""What a question type is in a release, one record a type: its name, category, the kind of its
answers, what its rows name (objects, a plan step, an annotation), its own cap, the rule its
evidence is held to, the reference reader's rule for it and the card's words for it.

These records are the release contract's part about question types. Everything that reads a
release by type reads them: :mod:`qagen.plumbing.schema`'s tuples, the JSON Schemas
(:mod:`qagen.plumbing.jsonschemas` writes the records into ``schemas/*.json``), ``validate`` (its
evidence check), ``audit``, ``stats``, the card and the reference reader. How a type's questions
are drawn and re-derived (its generator and its check) is the corpus's half of the same type:
each module of :mod:`qagen.corpus.questions` declares its types' records, and
:func:`qagen.corpus.qtypes.register` adds a new type's (docs/extending.md).

The order of the records (of the tables, the schemas and generation) is derived, never listed:
the questions, then the summary prompts, then the ood questions (:attr:`QTypeSpec.rank`), each
kind in the order its types became known. A name no record has is an error (:func:`spec`
raises), never a type quietly passed over.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

# yes_no: "yes" or "no" (balanced per episode); either_or: one of two options, the answer first
# half the time; step: a plan step's text; summary: what the episode did, in a sentence; count:
# "0" to "3", as often as each other per object type; object: an object type's words.
Answers = Literal["yes_no", "either_or", "step", "summary", "count", "object"]
# Whether a type's rows name a plan step (high_idx >= 0) or an annotation (annotation_idx >= 0):
# every row, no row, or some rows (a yes/no question names the step only when the answer is yes).
Names = Literal["always", "never", "some"]
# The categories a question type may have. Types of "summary" are prompts, not questions; types of
# "ood" live in the ood split, name no episode and are all answered "no".
CATEGORIES = ("object", "action", "temporal", "summary", "ood")
# Which states of its episode (the episodes config's rows) support a "yes" or an answer, the rule
# ``validate`` holds each row's ``evidence_states`` to: ``seen``, the states where the object type
# the answer names (else the first it names) is surely seen; ``named_step``, the states of the plan
# step ``high_idx`` names; ``side_step``, the states of one other step, before the named one for a
# type whose name ends in "before", after it otherwise; ``two_steps``, every state of two plan
# steps; ``seen_before_step`` / ``seen_in_step``, the states before / of the named step where the
# first object type named is surely seen; ``every_state``, every state; ``none``, no state (an ood
# question has no episode). A "no" has no evidence under every rule (a sure absence).
EvidenceRule = Literal["seen", "named_step", "side_step", "two_steps", "seen_before_step", "seen_in_step",
                       "every_state", "none"]


@dataclass(frozen=True)
class QTypeSpec:
    name: str
    category: str
    answers: Answers
    objects: int = 0  # how many AI2-THOR object types each question names (its `objects` column)
    step: Names = "never"
    annotation: Names = "never"
    most: int | None = None  # at most this many per episode whatever --max-per-type (None: no own cap)
    # validate's rule for the rows' evidence_states (None: the type writes none, as the extended
    # config's types: a release with episode rows cannot hold it)
    evidence: EvidenceRule | None = None
    # the reference reader's rule for it (``qagen prompts --rule``): a name of
    # :data:`qagen.evaluate.readers.RULES` ("": none, and the reader refuses the type's rows)
    reader: str = ""
    # how the card's list of types words it, a phrase shared by the types it words together
    # ("": the type's name)
    family: str = ""

    def __post_init__(self) -> None:
        for field, value, allowed in (("category", self.category, CATEGORIES),
                                      ("answers", self.answers, get_args(Answers)),
                                      ("step", self.step, get_args(Names)),
                                      ("annotation", self.annotation, get_args(Names)),
                                      ("evidence", self.evidence, (*get_args(EvidenceRule), None))):
            if value not in allowed:
                raise ValueError(f"question type {self.name}: {field} {value!r} is not one of {allowed}")
        if self.objects < 0 or (self.most is not None and self.most < 1):
            raise ValueError(f"question type {self.name}: objects {self.objects} (at least 0) or most "
                             f"{self.most} (at least 1, or None) out of range")

    def cap(self, max_per_type: int) -> int:
        """How many questions of this type an episode may ask in a run of ``max_per_type``."""
        return max_per_type if self.most is None else min(max_per_type, self.most)

    @property
    def question(self) -> bool:
        """One of the questions proper (what the paper counts), not a summary prompt or ood."""
        return self.category not in ("summary", "ood")

    @property
    def ood(self) -> bool:
        return self.category == "ood"

    @property
    def rank(self) -> int:
        """Where the type's kind goes in contract order: the questions, then the summary prompts,
        then the ood questions (a type registered later joins the end of its kind)."""
        return 2 if self.ood else 1 if self.category == "summary" else 0


# The yes/no types and object either/or (five pairs) keep generator 3's cap of ten whatever
# --max-per-type: asking more of an episode's few candidates lets the question text tell the
# answer (six pairs took complex action yes/no's text-only baseline over 0.55). Simple action
# either/or and the temporal types, whose answers are the episode's own steps, take the run's cap
# (docs/v4-counts.md).
OWN_CAP = 10

# The card's words for the shipped families (:func:`type_list`).
_OBJECT = "object yes/no and either/or"
_ACTION_YN = "simple and complex action yes/no"
_TEMPORAL = "simple/complex *just before* and *just after* (temporal order)"
_SUMMARY = "short and long summaries"
_OOD = 'in the `ood` split, out-of-distribution yes/no questions whose answer is always "no"'

_SHIPPED = (
    # The question types of the paper, in generation order (each draws after the ones above it,
    # and a question an earlier type asked is not asked again)...
    QTypeSpec("object_yes_no", "object", "yes_no", objects=1, most=OWN_CAP, evidence="seen",
              reader="seen", family=_OBJECT),
    QTypeSpec("object_either_or", "object", "either_or", objects=2, most=OWN_CAP, evidence="seen",
              reader="seen_option", family=_OBJECT),
    QTypeSpec("simple_action_yes_no", "action", "yes_no", step="some", most=OWN_CAP, evidence="named_step",
              reader="done", family=_ACTION_YN),
    QTypeSpec("complex_action_yes_no", "action", "yes_no", step="some", annotation="some", most=OWN_CAP,
              evidence="named_step", reader="done_in_words", family=_ACTION_YN),
    QTypeSpec("simple_action_either_or", "action", "either_or", step="always", evidence="named_step",
              reader="done_option", family="simple action either/or"),
    QTypeSpec("simple_just_before", "temporal", "step", step="always", evidence="side_step",
              reader="next_step", family=_TEMPORAL),
    QTypeSpec("complex_just_before", "temporal", "step", step="always", annotation="always",
              evidence="side_step", reader="next_step_in_words", family=_TEMPORAL),
    QTypeSpec("simple_just_after", "temporal", "step", step="always", evidence="side_step",
              reader="next_step", family=_TEMPORAL),
    QTypeSpec("complex_just_after", "temporal", "step", step="always", annotation="always",
              evidence="side_step", reader="next_step_in_words", family=_TEMPORAL),
    # ...then the two summary prompts...
    QTypeSpec("short_summary", "summary", "summary", annotation="always", evidence="every_state",
              reader="last_act", family=_SUMMARY),
    QTypeSpec("long_summary", "summary", "summary", evidence="every_state", reader="narrate",
              family=_SUMMARY),
    # ...and the out-of-distribution yes/no questions of split ood (qagen/data/ood.json).
    QTypeSpec("ood_ordinary", "ood", "yes_no", evidence="none", reader="no", family=_OOD),
    QTypeSpec("ood_extraordinary", "ood", "yes_no", evidence="none", reader="no", family=_OOD),
)

# Every known type, in contract order: the order of the tables, the schemas and generation. The
# order is the records' kinds (:attr:`QTypeSpec.rank`), then the order they became known in; no
# list elsewhere repeats it.
SPECS: dict[str, QTypeSpec] = {}


def _reorder() -> None:
    # in place: modules that imported SPECS hold this very dict
    ranked = sorted(SPECS.values(), key=lambda s: s.rank)  # stable: the order known within a kind
    SPECS.clear()
    SPECS.update((s.name, s) for s in ranked)


def spec(qtype: str) -> QTypeSpec:
    """The record of ``qtype``; a name without one is an error, not a type to pass over."""
    try:
        return SPECS[qtype]
    except KeyError:
        raise KeyError(f"question type {qtype!r} has no record in qagen.plumbing.qtypes "
                       f"(known: {', '.join(SPECS)})") from None


def names(
    *, category: str | None = None, answers: str | None = None, question: bool | None = None,
    ood: bool | None = None,
) -> tuple[str, ...]:
    """The known types that match every given condition, in contract order."""
    return tuple(
        s.name for s in SPECS.values()
        if (category is None or s.category == category) and (answers is None or s.answers == answers)
        and (question is None or s.question == question) and (ood is None or s.ood == ood)
    )


def order(qtypes) -> list[str]:
    """``qtypes`` in contract order; names without a record after them, sorted."""
    have = set(qtypes)
    known = [q for q in SPECS if q in have]
    return known + sorted(have - set(known))


def add_spec(s: QTypeSpec) -> None:
    """Make ``s`` a known type, after the others of its kind (questions, summary prompts, ood
    questions: :attr:`QTypeSpec.rank`). A name already known is an error."""
    if s.name in SPECS:
        raise ValueError(f"question type {s.name!r} already has a record")
    SPECS[s.name] = s
    _reorder()


def remove_spec(name: str) -> None:
    """Forget a type :func:`add_spec` added (the shipped types stay)."""
    if any(s.name == name for s in _SHIPPED):
        raise ValueError(f"question type {name!r} ships with qagen and cannot be removed")
    spec(name)
    del SPECS[name]


_WORDS = ("zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen "
          "sixteen seventeen eighteen nineteen twenty").split()


def count_word(n: int) -> str:
    """``n`` as the labels write a count of types ("nine"; digits past twenty)."""
    return _WORDS[n] if 0 <= n < len(_WORDS) else str(n)


def type_list(qtypes) -> str:
    """The card's list of ``qtypes`` in words, in contract order: each family's phrase once (a
    type without one by its name), the last after "and,"."""
    phrases: list[str] = []
    for q in order(qtypes):
        p = (SPECS[q].family or f"`{q}`") if q in SPECS else f"`{q}`"
        if p not in phrases:
            phrases.append(p)
    return phrases[0] if len(phrases) == 1 else "; ".join(phrases[:-1]) + "; and, " + phrases[-1]


def shipped(*, question: bool | None = None) -> tuple[str, ...]:
    """The types that ship with qagen (``question``: only those that are, or are not, questions
    proper), in contract order: what the labels count ("the nine question types")."""
    return tuple(s.name for s in _SHIPPED if question is None or s.question == question)


for _s in _SHIPPED:
    add_spec(_s)


__all__ = ["CATEGORIES", "OWN_CAP", "SPECS", "Answers", "EvidenceRule", "Names", "QTypeSpec", "add_spec",
           "count_word", "names", "order", "remove_spec", "shipped", "spec", "type_list"]
