"""Session fixtures shared across test packages."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

# A suite started in the background of a non-interactive shell (`pytest &`) inherits SIGINT
# ignored, and every process it starts would too (Python keeps an inherited SIG_IGN): the tests
# that press Ctrl-C on fly, a sweep or sim-vehicle need its default, as in a terminal. A handler
# of ours is reset to the default in the processes we start.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

from flying import fly  # noqa: E402


def pytest_configure(config):
    """One plan cache for the whole run (every xdist worker inherits it; groundstation.plan_cache),
    empty at its start: each planning problem is planned through `fly` once per run, and the
    user's own cache is left alone."""
    import os
    import tempfile

    if not hasattr(config, "workerinput") and "GROUNDSTATION_PLAN_CACHE" not in os.environ:
        config.stash[_PLAN_CACHE] = tempfile.TemporaryDirectory(prefix="pytest-plan-cache-")
        os.environ["GROUNDSTATION_PLAN_CACHE"] = config.stash[_PLAN_CACHE].name


def pytest_unconfigure(config):
    cache = config.stash.get(_PLAN_CACHE, None)
    if cache is not None:
        cache.cleanup()


_PLAN_CACHE = pytest.StashKey()


@pytest.fixture(scope="session")
def paper_flight(tmp_path_factory):
    """(completed process, run_dir, summary) of ONE lockstep flight of missions/paper.toml per
    session: every test that only reads a default flight shares it."""
    return fly(tmp_path_factory.mktemp("paper_flight"))


# The modules whose tests fly: they start sim-vehicle, a ground station, ArduPilot SITL or a
# third-party client as processes and fly (parts of) missions. With every test that reads the
# session's paper flight they carry the ``flight`` marker: ``pytest -m 'not flight'`` is the
# edit-test loop (the numerical cores, the protocol units, the import rules, the command line).
TESTS = Path(__file__).resolve().parent
FLIGHT_MODULES = frozenset(
    {
        "commands/test_failsafes.py",
        "commands/test_fly_arducopter.py",
        "commands/test_fly_connect.py",
        "commands/test_fly_connect_bind.py",
        "commands/test_fly_failures.py",
        "commands/test_fly_learned_wind.py",
        "commands/test_fly_loopback.py",
        "commands/test_fly_lossy.py",
        "commands/test_fly_mavproxy_lossy.py",
        "commands/test_fly_plan_file.py",
        "commands/test_fly_px4.py",
        "commands/test_fly_signed.py",
        "commands/test_fly_uncertain_eve.py",
        "commands/test_vehicle_flavour.py",
        "control/test_arducopter_sim_vehicle.py",
        "flight/test_replanning.py",
        "link/test_fuzz_in_path.py",
        "link/test_fuzz_mission.py",
        "link/test_mavlink_link_signing.py",
        "sim_vehicle/test_exit_with_parent.py",
        "sim_vehicle/test_gps_stamp.py",
        "sim_vehicle/test_px4_flavour.py",
        "sim_vehicle/test_px4_mavsdk.py",
        "sim_vehicle/test_vehicle_arducopter_like.py",
        "sim_vehicle/test_vehicle_batching.py",
        "sim_vehicle/test_vehicle_cli_clock.py",
        "sim_vehicle/test_vehicle_flavour_wind.py",
        "sim_vehicle/test_vehicle_flight.py",
        "sim_vehicle/test_vehicle_impairment.py",
        "sim_vehicle/test_vehicle_interop.py",
        "sim_vehicle/test_vehicle_protocol.py",
        "sim_vehicle/test_vehicle_sequence.py",
        "sim_vehicle/test_vehicle_setup_signing.py",
        "sim_vehicle/test_vehicle_signing.py",
        "sim_vehicle/test_vehicle_signing_attacks.py",
        "sim_vehicle/test_vehicle_spine_flight.py",
        "sweep/test_bench_sweep.py",
        "sweep/test_forked_vehicle.py",
        "sweep/test_remote_cluster.py",
        "sweep/test_sweep_flights.py",
        "telemetry/test_browser.py",
        "telemetry/test_robust.py",
        "telemetry/test_viewer.py",
    }
)


# The suite runs in parallel (pytest-xdist, ``-n 4 --dist loadgroup`` in pyproject's addopts):
# while one worker's realtime flight sleeps on its vehicle's clock, the others compute. Every test
# takes its own ports (bound to 0, or picked free), directories (tmp_path) and processes; what
# cannot be shared between two tests at once runs in one group, one test after the other, on one
# worker: the SITL instances (fixed instance numbers, so fixed TCP ports), the Rerun viewer (its
# fixed web and gRPC ports), and the tests that read the session's one paper flight (flown once).
XDIST_GROUPS: dict[str, frozenset[str]] = {
    # one real autopilot at a time (each takes a core at speed-up 10: beside each other and the
    # other workers' flights, PX4's 1 s offboard-loss failsafe fired), and the PX4 module's one
    # OFFBOARD flight flown once for its two tests; MAVSDK's flight of the real PX4 among them
    "sitl": frozenset(
        {
            "commands/test_fly_arducopter.py",
            "commands/test_fly_px4.py",
            "sim_vehicle/test_px4_mavsdk.py",
        }
    ),
    # the viewer's fixed ports, and the browser's render, one after another on another worker
    # (beside the autopilots they made the one group the suite's critical path)
    "viewer": frozenset({"telemetry/test_viewer.py", "telemetry/test_browser.py"}),
}
PAPER_FLIGHT_GROUP = "paper_flight"


def pytest_collection_modifyitems(config, items):
    listed = FLIGHT_MODULES.union(*XDIST_GROUPS.values())
    unknown = {m for m in listed if not (TESTS / m).is_file()}
    if unknown:
        raise pytest.UsageError(f"tests/conftest.py: no such test module {sorted(unknown)}")
    for item in items:
        module = Path(str(item.fspath)).relative_to(TESTS).as_posix()
        if module in FLIGHT_MODULES or "paper_flight" in item.fixturenames:
            item.add_marker(pytest.mark.flight)
        # one group per test (xdist joins two groups' names into a third): a module's first
        group = next((g for g, modules in XDIST_GROUPS.items() if module in modules), None)
        if group is None and "paper_flight" in item.fixturenames:
            group = PAPER_FLIGHT_GROUP
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
