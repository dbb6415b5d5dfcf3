"""What is checked and written about a built release: ``validate`` (schema, manifest,
checksums, and with ``--replay`` every answer re-derived by ``rederive``), ``audit`` (leakage
baselines), ``stats`` (counts and readers), ``holdout`` (zero-shot object sets) and the dataset
card (``card`` and its sections). Scoring predictions against a release is ``qagen.evaluate``'s."""
