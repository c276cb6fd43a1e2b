"""Sweeps: many real loopback lockstep flights of one mission on Dask (docs/sweep.md).

``spec`` (the TOML spec -> runs, pure), ``runner`` (one run on a worker, each command a process
from the worker's preloaded forkserver), ``engine`` (the client: Dask, plans, progress, stop),
``table`` (Parquet / CSV), ``progress``. Dask is imported only when a sweep runs.
"""
