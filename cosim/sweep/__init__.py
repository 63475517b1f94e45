"""Parameter studies: `python -m cosim.sweep STUDY.toml` runs every case of a study file as a
Dask task (a LocalCluster of worker processes, or an existing cluster with --scheduler) and
writes sweep.csv, figures and a summary table. See docs/sweep.md.

Nothing here imports `uvms`: the worker processes run the Python FMUs, which bring their own.
"""
