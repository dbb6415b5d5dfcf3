"""The corpus build: episodes and replay tables → questions → Parquet shards and a manifest.

``load`` (episodes + visibility per split) → ``prior_fit`` / ``priors`` (per room type) →
``generate`` (one episode's questions, by the generators in ``questions/``, registered in
``qtypes``) → ``rows`` → ``shards``; ``build`` runs them over a replay folder (``buildgen`` maps
the generation on the executor, ``buildcheck`` checks the inputs first)."""
