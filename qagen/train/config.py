"""The run configuration: one typed dataclass, saved in full with every checkpoint.

A checkpoint must say exactly how it was made, so ``qagen eval`` and ``--resume`` never
depend on flags being repeated correctly; ``SHAPE_FIELDS`` are the ones a resumed run may
not change, because they decide the shapes (or the meaning) of the saved weights.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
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


@dataclass
class TrainConfig:
    release: str
    out: str
    replay: str | None = None
    features: str = "symbolic"
    features_dir: str | None = None  # precomputed features (and the blind base when it is precomputed)
    blind_base: str = "symbolic"  # the feature kind whose frame shape ``blind`` copies
    model: str = "tiny"
    questions: str = "static"
    epochs: int = 10
    batch_size: int = 32
    lr: float = 1e-3
    # Linear warmup of the learning rate from lr/warmup_steps to lr over the first optimizer
    # steps (0: none); counted over the whole run, so a resumed run continues the same ramp.
    warmup_steps: int = 0
    seed: int = 0
    max_episodes: int | None = None  # first N train episodes by sorted id (None: all)
    max_frames: int = 32
    max_frame_tokens: int = 256  # symbolic_tokens: words of the episode text
    frame_pool: str | None = None  # None: "max" for symbolic, "pick" otherwise
    bridge_channels: tuple[int, ...] = (1024, 128, 32)
    # Overrides of a config model's T5 shape (d_model, d_ff, num_layers, num_decoder_layers,
    # num_heads, d_kv); None: the named shape as it is. Not allowed with pretrained weights.
    model_shape: dict[str, int] | None = None
    # > 0: each encoder self-attention layer's query projection starts as its key projection
    # times this factor (T5's init draws them apart), so a token attends at once to the tokens
    # with its own embedding: "was there a drawer?" to the word "drawer" of the episode text
    # (symbolic_tokens). 0: T5's random init. Only the start differs; both are trained.
    tied_qk_init: float = 0.0
    max_question_len: int = 48
    max_answer_len: int = 160
    min_word_count: int = 1  # word tokenizer: keep words seen at least this often in train
    questions_per_type: int = 1  # per episode per epoch (the paper: one of each type)
    # Per-qtype counts that replace questions_per_type (and the one summary) for those qtypes.
    questions_per_qtype: dict[str, int] | None = None
    # Shuffle each epoch's examples across episodes before batching. Off, a batch holds the
    # consecutive examples of two or three episodes (k questions of each type each), so its
    # gradient sees few episodes' frames.
    shuffle_examples: bool = False
    # With shuffle_examples: the shuffled examples are cut into runs of this many batches, and
    # each run is ordered by its episodes' frame lengths before it is batched, so a batch pads
    # its episode texts (symbolic_tokens) to about their own length rather than to the longest
    # of ~30 random episodes (1-2x the median). 0 or 1: batches as shuffled.
    length_group_batches: int = 0
    train_qtypes: tuple[str, ...] | None = None  # train only these qtypes (None: all, summaries included)
    holdout_set: int | None = None
    holdout_qa: str = "keep"
    holdout_file: str | None = None  # None: <release>/holdout.json
    threads: int | None = None  # torch intra-op threads (None: torch's default)
    device: str = "cpu"
    progress: bool = True
    extra: dict[str, Any] = field(default_factory=dict)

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
            if unknown or any(v < 0 for v in self.questions_per_qtype.values()):
                raise ValueError(
                    f"config questions_per_qtype: unknown qtypes or negative counts: "
                    f"{', '.join(unknown) or self.questions_per_qtype}"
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
        return cls(**d)


# Fields a resumed run must share with its checkpoint.
SHAPE_FIELDS = (
    "features",
    "blind_base",
    "model",
    "bridge_channels",
    "model_shape",
    "max_frames",
    "max_frame_tokens",
    "frame_pool",
    "min_word_count",
    "max_episodes",
    "holdout_set",
    "holdout_qa",
    "holdout_file",
    "seed",
    "questions",
    "train_qtypes",
)
