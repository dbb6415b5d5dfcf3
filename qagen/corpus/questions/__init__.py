"""The question generators, one small module per family, each declaring its types' records
(``RECORDS``: generator, answer check, evidence, prior fit), which :mod:`qagen.corpus.qtypes`
collects into one table."""

from .actions import SentencePool, sentence_negative, step_negative
from .base import QA, CheckContext, Context, EpisodeFacts, NoQuestion, Step, episode_facts
from .objects import object_negatives, object_positives, type_phrase

__all__ = ["QA", "CheckContext", "Context", "EpisodeFacts", "NoQuestion", "SentencePool", "Step",
           "episode_facts", "object_negatives", "object_positives", "sentence_negative", "step_negative",
           "type_phrase"]
