"""Scoring a model against a built release, a consumer of the release like the viewer and the
trainer: ``prompts`` writes what a model may read (the episode as text, the question, its answer
format), ``readers`` holds the reference reader's rule per type (answering from that text alone),
``predictions`` reads and checks a predictions file, ``score`` grades it like the paper's Tables 1,
2 and 4 with the release's baselines beside (``score_report`` writes it as Markdown), ``metrics``
is the one definition of normalisation, exact match, ROUGE and BLEU, and ``aliases`` the type-word
table Table 2 reads."""
