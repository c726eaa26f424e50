"""Outcomes: the metrics of what each episode did, stored once at upload, and the ratings.

``models.outcomes`` defines every metric (pure numpy); this package stores and reads them
(table ``episode_outcome``: metrics, flexion, extension, the per-movement table,
``outcomes_version``). Design: ``docs/design/outcomes.md`` ("Outcome metrics").

``store``    compute and insert the rows of just-stored episodes, in the upload's transaction
``service``  the use cases: ``refresh`` (recompute older ``OUTCOMES_VERSION`` rows), the ratings
``queries``  the reads: per episode, per pair, the outcomes answer and its CSV rows, the ratings

This ``__init__`` imports nothing: import the module (``from backend.outcomes import queries``).
``backend.sessions`` imports ``store`` to store outcomes at upload, and importing ``store``
runs this file first, so re-exporting ``service`` or ``queries`` here (both lead back to
``backend.sessions``) would be an import cycle (ADR 0022).
"""
