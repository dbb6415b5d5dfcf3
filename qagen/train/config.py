"""The run configuration: one typed dataclass, saved in full with every checkpoint.

A checkpoint must say exactly how it was made, so ``qagen eval`` and ``--resume`` never
depend on flags being repeated correctly; ``SHAPE_FIELDS`` are the ones a resumed run may
not change, because they decide the shapes (or the meaning) of the saved weights.
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any

from qagen.plumbing.schema import CATEGORY

FEATURE_KINDS = ("symbolic", "blind", "precomputed", "scene", "symbolic_tokens")
QUESTION_SOURCES = ("static", "online")
# What a held-out train episode keeps besides losing its summaries: every question, none, only
# the four temporal types, or only the five yes/no and either/or types (the paper's Table 3 arms).
HOLDOUT_QA = ("keep", "drop", "temporal", "nontemporal")
FRAME_POOLS = ("pick", "max")
# Model names that are random-initialised from a T5 config (no download); anything else is a path.
CONFIG_MODELS = ("tiny", "t5-small-config", "t5-base-config")
MODEL_SHAPE_KEYS = ("d_model", "d_ff", "num_layers", "num_decoder_layers", "num_heads", "d_kv")


def opt(default: Any = MISSING, help: str = "", factory: Any = MISSING) -> Any:  # noqa: A002
    """A field with its command-line help (``qagen.train.options`` reads it)."""
    if factory is not MISSING:
        return field(default_factory=factory, metadata={"help": help})
    return field(default=default, metadata={"help": help})


def _temporal_pairs() -> dict[str, int]:
    return {q: 2 for q, c in CATEGORY.items() if c == "temporal"}


@dataclass
class TrainConfig:
    """One run's settings. The defaults are the protocol that learns on the 2-core CPU
    (docs/train-results.md): symbolic words, queries starting as the keys, shuffled and
    length-grouped batches, 6 questions of each type and 2 of each temporal type per episode."""

    release: str = opt(help="release folder (shards + manifest.json)")
    out: str = opt(help="run folder: checkpoints/, config.json, history.json")
    replay: str | None = opt(None, "replay tables (states/<split>.parquet), for symbolic and scene features")
    features: str = opt(
        "symbolic_tokens",
        "symbolic_tokens (what the robot saw and did, as words) | symbolic (the same as a multi-hot "
        "through the bridge) | blind | precomputed | scene (room type + scene id only)",
    )
    features_dir: str | None = opt(None, "precomputed features: <dir>/<split>/<episode_id>.pt")
    blind_base: str = opt("symbolic", "the feature kind whose frame shape blind copies")
    model: str = opt("tiny", "tiny | t5-small-config | t5-base-config (random init) or a local path")
    questions: str = opt("static", "static (the shards) | online (qagen.generate; reads --replay)")
    epochs: int = opt(6, "passes over the train episodes")
    batch_size: int = opt(32, "examples per optimizer step")
    lr: float = opt(2e-3, "Adam learning rate (1e-4 suits pretrained t5-base)")
    warmup_steps: int = opt(
        0, "linear learning-rate warmup over this many optimizer steps (counted over the whole run)"
    )
    seed: int = opt(0, "seeds the episode sample, the init and every draw")
    max_episodes: int | None = opt(None, "train on a seeded sample of this many episodes (default: all)")
    max_frames: int = opt(32, "cap on frames per episode (window pooling beyond it)")
    max_frame_tokens: int = opt(256, "symbolic_tokens: words of the episode text")
    frame_instances: bool = opt(
        False,
        "symbolic_tokens: besides each type's first mention, each later instance at its first sight, "
        "numbered (\"apple 2\", up to a 4th): what \"how many apples did you see?\" needs",
    )
    frame_plan_steps: bool = opt(
        False,
        "symbolic_tokens: a heat, cool or clean plan step's own words (\"heat apple\") at its first "
        "state: no low action says them",
    )
    frame_pool: str | None = opt(None, "pick | max (default: max for symbolic, pick otherwise)")
    bridge_channels: tuple[int, ...] = opt((1024, 128, 32), "the bridge's 1x1 convolution widths")
    model_shape: dict[str, int] | None = opt(
        None, "overrides of a config model's T5 shape, e.g. d_model=128,num_heads=8 (not with weights)"
    )
    tied_qk_init: float = opt(
        1.0,
        "> 0: the encoder's query projections start as this times its key projections, so a "
        "question word attends at once to the same word of the episode text (0: T5's init)",
    )
    match_loss: float = opt(
        1.0,
        "> 0 (symbolic_tokens): weight of an auxiliary loss: from the encoder's output at each "
        "question word, does the word occur in the episode text? (labels from the inputs alone)",
    )
    max_question_len: int = opt(48, "question tokens kept")
    max_answer_len: int = opt(160, "answer tokens kept (and generated for summaries)")
    min_word_count: int = opt(1, "word tokenizer: keep words seen at least this often in train")
    questions_per_type: int = opt(6, "questions of each type per episode per epoch (the paper: 1)")
    questions_per_qtype: dict[str, int] | None = opt(
        help="per-qtype counts that replace --questions-per-type (default: 2 of each temporal type)",
        factory=_temporal_pairs,
    )
    shuffle_examples: bool = opt(
        True, "shuffle each epoch's examples across episodes (else a batch holds 2-3 episodes)"
    )
    length_group_batches: int = opt(
        8, "after shuffling, order each run of this many batches by episode length (0: off)"
    )
    train_qtypes: tuple[str, ...] | None = opt(
        None, "comma-separated qtypes of --release to train on (default: all, summaries included)"
    )
    extended: str | None = opt(
        None,
        "a release-shaped folder of the extended config (manifest \"config\": \"extended\"): also "
        "train on its rows of the sampled episodes (qagen eval scores them too)",
    )
    extended_per_type: int = opt(
        1, "--extended: questions of each extended type per episode per epoch (or --questions-per-qtype)"
    )
    holdout_set: int | None = opt(None, "zero-shot: holdout set id in <release>/holdout.json")
    holdout_qa: str = opt(
        "keep", "QA rows of held-out train episodes: keep | drop | temporal | nontemporal (only those)"
    )
    holdout_file: str | None = opt(None, "holdout sets file (default: <release>/holdout.json)")
    threads: int | None = opt(None, "torch intra-op threads (default: torch's)")
    device: str = opt("cpu", "torch device")
    progress: bool = opt(True, "progress bars")
    extra: dict[str, Any] = opt(help="free-form notes saved with the run", factory=dict)

    def __post_init__(self) -> None:
        self.bridge_channels = tuple(int(c) for c in self.bridge_channels)
        if self.train_qtypes is not None:
            self.train_qtypes = tuple(self.train_qtypes)
            unknown = sorted(set(self.train_qtypes) - set(CATEGORY))
            if unknown or not self.train_qtypes:
                raise ValueError(f"config train_qtypes: unknown or empty: {', '.join(unknown) or '-'}")
        checks = [
            ("features", self.features, FEATURE_KINDS),
            ("blind_base", self.blind_base, ("symbolic", "precomputed")),
            ("questions", self.questions, QUESTION_SOURCES),
            ("holdout_qa", self.holdout_qa, HOLDOUT_QA),
        ]
        if self.frame_pool is not None:
            checks.append(("frame_pool", self.frame_pool, FRAME_POOLS))
        for name, value, allowed in checks:
            if value not in allowed:
                raise ValueError(f"config {name}: {value!r} is not one of {', '.join(allowed)}")
        for name in (
            "epochs", "batch_size", "max_frames", "max_frame_tokens", "max_question_len", "max_answer_len"
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"config {name}: must be >= 1, got {getattr(self, name)}")
        if not self.bridge_channels:
            raise ValueError("config bridge_channels: needs at least one width")
        if self.questions_per_qtype is not None:
            self.questions_per_qtype = {str(k): int(v) for k, v in dict(self.questions_per_qtype).items()}
            unknown = sorted(set(self.questions_per_qtype) - set(CATEGORY))
            if unknown:  # the extended types' names, from their records (loaded only when asked for)
                from qagen.corpus.extended import NAMES

                unknown = sorted(set(unknown) - set(NAMES))
            if unknown or any(v < 0 for v in self.questions_per_qtype.values()):
                raise ValueError(
                    f"config questions_per_qtype: unknown qtypes or negative counts: "
                    f"{', '.join(unknown) or self.questions_per_qtype}"
                )
        if self.extended_per_type < 0:
            raise ValueError(f"config extended_per_type: must be >= 0, got {self.extended_per_type}")
        if (self.frame_instances or self.frame_plan_steps) and self.features != "symbolic_tokens":
            raise ValueError(
                f"config frame_instances / frame_plan_steps: only for symbolic_tokens features, "
                f"not {self.features!r}"
            )
        if self.warmup_steps < 0:
            raise ValueError(f"config warmup_steps: must be >= 0, got {self.warmup_steps}")
        if self.model_shape is not None:
            self.model_shape = {str(k): int(v) for k, v in dict(self.model_shape).items()}
            unknown = sorted(set(self.model_shape) - set(MODEL_SHAPE_KEYS))
            if unknown:
                raise ValueError(
                    f"config model_shape: unknown keys {', '.join(unknown)} "
                    f"(allowed: {', '.join(MODEL_SHAPE_KEYS)})"
                )
            if self.model not in CONFIG_MODELS:
                raise ValueError(
                    f"config model_shape: only for {', '.join(CONFIG_MODELS)}, not {self.model!r}"
                )

    @property
    def pool(self) -> str:
        return self.frame_pool or ("max" if self.base_kind == "symbolic" else "pick")

    @property
    def base_kind(self) -> str:
        """The kind that decides the frame shape: ``blind`` borrows its base's."""
        return self.blind_base if self.features == "blind" else self.features

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["bridge_channels"] = list(self.bridge_channels)
        if self.train_qtypes is not None:
            d["train_qtypes"] = list(self.train_qtypes)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"config: unknown fields {', '.join(unknown)}")
        return cls(**{**ADDED_LATER, **d})


# Fields added after runs were saved, with the value a saved run that lacks them was trained with
# (not today's default).
ADDED_LATER: dict[str, Any] = {
    "match_loss": 0.0, "frame_instances": False, "frame_plan_steps": False, "extended": None,
}

# Fields a resumed run must share with its checkpoint.
SHAPE_FIELDS = (
    "features",
    "blind_base",
    "model",
    "bridge_channels",
    "model_shape",
    "match_loss",
    "max_frames",
    "max_frame_tokens",
    "frame_instances",
    "frame_plan_steps",
    "frame_pool",
    "min_word_count",
    "max_episodes",
    "holdout_set",
    "holdout_qa",
    "holdout_file",
    "seed",
    "questions",
    "train_qtypes",
    "extended",
)
