"""Archive reprocessing: ``vivride catalog`` (issue 11).

The archive's files are scanned (:mod:`.archive`), ordered by data time, de-duplicated and cut
into time slices with a warm-up (:mod:`.plan`); each slice is one Dask task that drives the one
pipeline through :func:`vivride_ros.replay.replay` (:mod:`.tasks`); the slices' outputs are
stitched and verified against each other, then turned into the event catalogue, the update
trend, the 10-minute-rule baseline and a summary (:mod:`.events`, :mod:`.output`).
:mod:`.engine` runs it all on a Dask cluster. Nothing here re-implements a step of the pipeline.
"""
