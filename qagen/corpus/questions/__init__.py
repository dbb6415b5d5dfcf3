"""The question generators, one small module per family; :mod:`qagen.corpus.qtypes` declares the
types (category, generator, answer check, prior fit) in one table."""

from .actions import SentencePool, sentence_negative, step_negative
from .base import QA, CheckContext, Context, EpisodeFacts, NoQuestion, Step, episode_facts
from .objects import object_negatives, object_positives, type_phrase

__all__ = ["QA", "CheckContext", "Context", "EpisodeFacts", "NoQuestion", "SentencePool", "Step",
           "episode_facts", "object_negatives", "object_positives", "sentence_negative", "step_negative",
           "type_phrase"]
