"""Where episodes come from: ALFRED's archives or tree (``alfred``), the episode model
(``episode``), ingest into ``episodes/<split>.parquet`` (``ingest``) and the paths of the
replay's tables (``replay_tables``). Both the ``replay`` package and the corpus read these."""
