"""Sweeps: many real loopback lockstep flights of one mission on Dask (docs/sweep.md).

``spec`` (the TOML spec -> runs, pure), ``runner`` (one run on a worker), ``flyserver`` (the
worker's warm, forking command runner), ``engine`` (the client: Dask, plans, progress, stop),
``table`` (Parquet / CSV), ``progress``. Dask is imported only when a sweep runs.
"""
