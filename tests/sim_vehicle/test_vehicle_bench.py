"""`python -m sim_vehicle.bench parts` times the wind model on a replay of a flight's inputs: the
replay must give the flight's winds again (the same seed, the same draws, the same arithmetic),
or what it times is not what the flight ran."""

from __future__ import annotations

import re

from sim_vehicle import bench


def test_parts_bench_replays_the_flights_winds_and_reports_median_and_p99(capsys):
    bench.bench_parts()  # raises if the replayed wind differs from the flight's
    out = capsys.readouterr().out
    for part in ("wind sample", "dynamics.advance"):
        line = next(x for x in out.splitlines() if part in x)
        m = re.search(r"n=(\d+) median ([\d.]+) us, p99 ([\d.]+) us", line)
        assert m is not None, line
        n, median, p99 = int(m[1]), float(m[2]), float(m[3])
        assert n == bench.FLIGHT_TICKS and 0.0 < median <= p99
