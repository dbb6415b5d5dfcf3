"""``--questions online``: fresh questions each epoch from ``qagen.generate``, as ``qagen build`` makes them.

Episodes, visibility and facts come from the replay folder (``<replay>/episodes`` and the
replay tables, exactly what the build reads); priors from ``<release>/priors.json``, so the
fresh questions follow the release's distribution. Summaries still come from the shards,
so the holdout's summary filter applies unchanged. Each (epoch, episode) draws with its own
generator seeded from (run seed, epoch, episode id).
"""

from __future__ import annotations

from pathlib import Path

from qagen.plumbing.schema import QUESTION_QTYPES

from .data import Example, rng_for


class OnlineQuestions:
    def __init__(self, release: str | Path, replay: str | Path | None, episode_ids: set[str]):
        try:
            from qagen.corpus.generate import generate
            from qagen.corpus.load import load_split
            from qagen.corpus.priors import Priors
            from qagen.corpus.questions.actions import room_pools
        except ImportError as e:  # the trainer runs without the corpus stage's dependencies
            raise RuntimeError(
                f"--questions online needs qagen.generate, which cannot be imported: {e}"
            ) from e
        if not replay:
            raise ValueError("--questions online needs --replay DIR (episodes + replay tables)")
        priors = Path(release) / "priors.json"
        if not priors.exists():
            raise FileNotFoundError(f"{priors}: release priors not found (needed by --questions online)")
        self._generate = generate
        self.priors = Priors.load(priors)
        split = load_split(Path(replay), "train")
        self.pool = room_pools(f for _, _, f in split.usable)
        self.usable = {
            ep.episode_id: (ep, vis, f) for ep, vis, f in split.usable if ep.episode_id in episode_ids
        }
        self.missing = sorted(episode_ids - set(self.usable))

    def questions(self, episode_id: str, seed: int, epoch: int) -> dict[str, list[Example]]:
        """qtype → freshly generated examples of one episode for one epoch."""
        ep, vis, facts = self.usable[episode_id]
        rows = self._generate(
            ep,
            vis,
            rng_for(seed, "online", epoch, episode_id),
            self.priors.max_per_type,
            priors=self.priors,
            pool=self.pool,
            facts=facts,
            qtypes=QUESTION_QTYPES,
        )
        out: dict[str, list[Example]] = {}
        for r in rows:
            out.setdefault(r["qtype"], []).append(
                Example(
                    r["question_id"],
                    "train",
                    r["episode_id"],
                    r["task_path"],
                    r["qtype"],
                    r["question"],
                    r["answer"],
                )
            )
        return out
