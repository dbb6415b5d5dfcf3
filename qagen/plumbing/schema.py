"""The corpus contract shared by build, validate, audit, stats, loaders and the trainer.

A release folder holds ``<split>/part-NNNNN.parquet`` shards (one row a question, columns
below) and ``manifest.json``. ``schemas/qa_row.schema.json`` and
``schemas/manifest.schema.json`` are the JSON-Schema form of the same contract.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import pyarrow as pa

# the split names are defined once, with the checks that use them
from .errors import QA_SPLITS as QA_SPLITS
from .qtypes import CATEGORIES as CATEGORIES
from .qtypes import SPECS, names

SCHEMA_VERSION = "1.0"
OOD_SPLIT = "ood"

# The shipped question types by kind, read from their records (:mod:`qagen.plumbing.qtypes`)
# when this module loads. Code that must also see a type registered later (the release tools)
# asks :func:`qagen.plumbing.qtypes.names` instead.
QUESTION_QTYPES = names(question=True)  # the nine question types of the paper
SUMMARY_QTYPES = names(category="summary")  # the two summary prompts
OOD_QTYPES = names(ood=True)  # out-of-distribution yes/no questions (all answered "no"), split ``ood``
QTYPES = tuple(SPECS)

YES_NO_QTYPES = names(answers="yes_no", ood=False)
EITHER_OR_QTYPES = names(answers="either_or")
TEMPORAL_QTYPES = names(category="temporal")



class _Categories(Mapping[str, str]):
    """qtype → category, read from the records each time: a type registered after this module
    loaded has its category here too (the tuples above are the shipped types')."""

    def __getitem__(self, qtype: str) -> str:
        return SPECS[qtype].category

    def __iter__(self) -> Iterator[str]:
        return iter(SPECS)

    def __len__(self) -> int:
        return len(SPECS)

    def __repr__(self) -> str:
        return repr(dict(self))


CATEGORY: Mapping[str, str] = _Categories()

# Column order and Arrow types of every shard. Low-cardinality strings are dictionary
# encoded by the writer (Parquet dictionary pages), not by the Arrow type, so every reader
# sees plain strings.
QA_ARROW_SCHEMA = pa.schema(
    [
        ("question_id", pa.string()),  # "{episode_id}/{qtype}/{k:02d}"
        ("split", pa.string()),
        ("episode_id", pa.string()),  # ALFRED task_id ("" for ood)
        ("task_path", pa.string()),  # as in oct21.json ("" for ood)
        ("scene", pa.string()),  # "FloorPlan202" ("" for ood)
        ("task_type", pa.string()),
        ("qtype", pa.string()),
        ("category", pa.string()),
        ("question", pa.string()),
        ("answer", pa.string()),
        ("choices", pa.list_(pa.string())),  # either/or: the two options in presented order
        ("objects", pa.list_(pa.string())),  # AI2-THOR types named by an object question
        ("high_idx", pa.int32()),  # plan step named, -1 if none
        ("annotation_idx", pa.int32()),  # annotation used, -1 if none
        # state_idx of the episode's states that support the answer (episodes/<split> rows);
        # [] where the answer is a sure absence
        ("evidence_states", pa.list_(pa.int32())),
    ]
)
QA_COLUMNS = tuple(QA_ARROW_SCHEMA.names)
EVIDENCE_COLUMN = "evidence_states"

# Every column has one role. *input*: what a model may read (the question rows' text, and the keys
# that join a question to its episode's rows of the episodes config); *answer*: the gold; *analysis*:
# what the generator knew of the answer or the plan, for error analysis and the audit only. From
# generator 7 the question rows (``<split>/part-*.parquet``, what ``pd.read_parquet`` and
# ``load_dataset`` return by default) hold the inputs and the answer, and every analysis column
# lives in the annotations config (``annotations/<split>/part-*.parquet``), keyed by ``question_id``,
# row for row with the question shards. Measured on releases/v6, where they sat beside the question:
# ``evidence_states`` non-empty gives every yes/no answer, ``high_idx >= 0`` every action yes/no
# answer, the task folder (``task_path``, ``task_type``) most of them.
INPUT, ANSWER, ANALYSIS = "input", "answer", "analysis"
COLUMN_ROLES = {
    "question_id": INPUT, "split": INPUT, "episode_id": INPUT, "qtype": INPUT, "question": INPUT,
    "choices": INPUT, "answer": ANSWER,
    "task_path": ANALYSIS, "scene": ANALYSIS, "task_type": ANALYSIS, "category": ANALYSIS,
    "objects": ANALYSIS, "high_idx": ANALYSIS, "annotation_idx": ANALYSIS, EVIDENCE_COLUMN: ANALYSIS,
}
ANNOTATIONS_DIR = "annotations"
# The columns a release of this code keeps in its annotations config (beside ``question_id``),
# as its rules.json's ``annotations`` lists them; a release made before has none there.
ANNOTATION_COLUMNS = tuple(c for c in QA_COLUMNS if COLUMN_ROLES[c] == ANALYSIS)


def stored_columns(columns, annotations=()) -> tuple[list[str], list[str]]:
    """The columns of a release's question shards and of its annotation shards (``[]`` when it has
    none), from its rules' ``columns`` (the whole row, in order) and ``annotations``."""
    moved = set(annotations)
    questions = [c for c in columns if c not in moved]
    return questions, (["question_id"] + [c for c in columns if c in moved]) if moved else []


def qa_arrow_schema(columns) -> pa.Schema:
    """The shard schema of a release whose rules list ``columns`` (``rules.json``'s ``columns``:
    a release made before a column was added has none of it)."""
    return pa.schema([QA_ARROW_SCHEMA.field(c) for c in columns])


# The episodes config (from generator 5 on): ``episodes/<split>/part-NNNNN.parquet``, one row per
# replay state (qagen.corpus.episode_rows), in (episode_id, state_idx) order.
EPISODES_DIR = "episodes"
EPISODE_ARROW_SCHEMA = pa.schema([
    ("split", pa.string()),
    ("episode_id", pa.string()),  # ALFRED task_id, as in the question rows
    ("state_idx", pa.int32()),  # state k: low action k is taken from it; the last state is the final one
    ("high_idx", pa.int32()),  # the plan step of low action k (the final state: the last action's)
    ("action", pa.string()),  # AI2-THOR action taken from the state; "End" for the final state
    ("action_targets", pa.list_(pa.string())),  # its target's type, then the receptacle's (PutObject)
    ("x", pa.float64()),  # agent position, metres
    ("y", pa.float64()),
    ("z", pa.float64()),
    ("rotation", pa.float64()),  # degrees, 0 = +z, 90 = +x
    ("horizon", pa.float64()),  # degrees, positive looks down
    ("seen_types", pa.list_(pa.string())),  # surely seen at this state, sorted
    ("seen_object_ids", pa.list_(pa.string())),  # their AI2-THOR objectIds, sorted
    ("uncertain_types", pa.list_(pa.string())),  # may be in view here, not surely seen; sorted
    ("frame", pa.string()),  # ALFRED's image_name of the state's frame; null where ingest got none
])
EPISODE_COLUMNS = tuple(EPISODE_ARROW_SCHEMA.names)
