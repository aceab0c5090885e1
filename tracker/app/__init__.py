"""qftrack's application: the pipeline over recorded runs and everything around it.

:mod:`tracker.app.pipeline` (odometry → detection → tracking, one process),
:mod:`tracker.app.outputs` (the CSV outputs), :mod:`tracker.app.settings` (the run settings:
every package's config in one TOML file), :mod:`tracker.app.evaluation` and
:mod:`tracker.app.metrics` (scores against ground truth), :mod:`tracker.app.oracle` (the
ground truth's legs as a detector), :mod:`tracker.app.plots`, :mod:`tracker.app.batch`
(many runs on a process pool or a Dask cluster) and :mod:`tracker.app.cli` (``qftrack``).
The application sees every package; no package imports it.
"""
