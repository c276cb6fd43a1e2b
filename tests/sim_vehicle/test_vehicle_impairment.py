"""Link impairment (sim_vehicle/impairment.py) and the lockstep step sequence numbers.

The pure channel is checked against independent computations (binomial bounds on the loss,
delivery times from the offer times, order); the SIM_STEP dedupe over real UDP against the real
sim-vehicle process (a repeated seq is re-ACKed, never stepped).
"""

from __future__ import annotations

import math
import os
import re
import signal
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from sim_vehicle_harness import SIM_STEP, running_vehicle  # noqa: E402

from sim_vehicle.impairment import (  # noqa: E402
    REORDER_HOLD_S,
    Channel,
    ImpairmentParams,
    LinkImpairment,
    datagram_class,
)
from sim_vehicle.params import ParamStore  # noqa: E402


def _binomial_ok(k: int, n: int, p: float, z: float = 4.5) -> bool:
    """k within z standard deviations of n p (a false failure ~1e-5)."""
    return abs(k - n * p) <= z * math.sqrt(n * p * (1 - p))


def test_loss_rate_matches_the_parameter_per_class_and_in_total():
    ch = Channel(ImpairmentParams(loss_pct=20.0), seed=3, direction="up")
    n = 20_000
    for i in range(n):
        ch.offer(0.0, i, cls=i % 3)
    got = ch.due(None)
    assert len(got) + ch.counts.lost == n == ch.counts.offered
    assert _binomial_ok(ch.counts.lost, n, 0.2), ch.counts.lost
    for c in range(3):  # every class sees the same rate
        assert _binomial_ok(ch.counts.lost_by_class[c], math.ceil((n - c) / 3), 0.2)
    assert got == sorted(got)  # no latency, no jitter: the order is kept


def test_latency_and_jitter_set_the_delivery_time_on_the_vehicle_clock():
    p = ImpairmentParams(latency_s=0.1, jitter_s=0.05)
    ch = Channel(p, seed=1, direction="down")
    offered = {i: 0.01 * i for i in range(2000)}
    for i, t in offered.items():
        ch.offer(t, i, cls=33)
    # nothing is due before its offer time + latency
    assert ch.due(offered[0] + 0.0999) == []
    delivered_at: dict[int, float] = {}
    t = 0.0
    while len(ch):
        t = round(t + 0.001, 6)
        for i in ch.due(t):
            delivered_at[i] = t
    delays = np.array([delivered_at[i] - offered[i] for i in offered])
    assert len(delays) == 2000
    assert delays.min() >= 0.1 - 1e-6 and delays.max() <= 0.15 + 0.001 + 1e-6
    # uniform on [0.1, 0.15] (1 ms delivery grid): mean 0.125 +- 4.5 sigma of the mean
    assert abs(delays.mean() - 0.1255) < 4.5 * 0.05 / math.sqrt(12 * 2000) + 1e-3
    # jitter of 50 ms over 10 ms spacing reorders some
    order = sorted(offered, key=lambda i: (delivered_at[i], i))
    assert order != sorted(order)


def test_reorder_holds_datagrams_back_and_dup_delivers_twice():
    ch = Channel(ImpairmentParams(reorder_pct=10.0, dup_pct=10.0), seed=5, direction="up")
    n = 5000
    for i in range(n):
        ch.offer(0.001 * i, i, cls=0)
    out = ch.due(None)
    assert _binomial_ok(ch.counts.reordered, n, 0.1)
    assert _binomial_ok(ch.counts.duplicated, n, 0.1)
    assert len(out) == n + ch.counts.duplicated
    # a reordered datagram comes REORDER_HOLD_S late: ~50 later ones (1 ms apart) overtake it
    first = {}
    for pos, i in enumerate(out):
        first.setdefault(i, pos)
    overtaken = [pos - i for i, pos in first.items() if pos - i > 20]
    assert len(overtaken) >= 0.8 * ch.counts.reordered
    assert REORDER_HOLD_S == 0.05


def test_blackout_drops_everything_in_its_window_and_nothing_outside():
    ch = Channel(ImpairmentParams(outage_start_s=10.0, outage_s=2.0), seed=0, direction="down")
    times = np.arange(0.0, 20.0, 0.01)
    for i, t in enumerate(times):
        ch.offer(float(t), i, cls=0)
    got = set(ch.due(None))
    inside = {i for i, t in enumerate(times) if 10.0 <= t < 12.0}
    assert ch.counts.blacked_out == len(inside) == 200
    assert got == set(range(len(times))) - inside


def test_clock_traffic_is_only_lost_or_duplicated_never_delayed_or_blacked_out():
    p = ImpairmentParams(loss_pct=30.0, dup_pct=10.0, latency_s=1.0, outage_s=1e6)
    ch = Channel(p, seed=2, direction="up")
    copies = [ch.clock_copies() for _ in range(10_000)]
    assert set(copies) <= {0, 1, 2}
    assert _binomial_ok(copies.count(0), 10_000, 0.3)
    assert ch.counts.blacked_out == 0 and len(ch) == 0


def test_the_same_seed_gives_the_same_fates_and_other_classes_do_not_shift_them():
    p = ImpairmentParams(loss_pct=25.0, jitter_s=0.02)

    def setpoint_fates(seed: int, heartbeats_between: int) -> list:
        ch = Channel(p, seed=seed, direction="up")
        for k in range(500):
            for _ in range(heartbeats_between):
                ch.offer(0.1 * k, ("hb", k), cls=0)
            ch.offer(0.1 * k, ("sp", k), cls=84)
        return [x for x in ch.due(None) if x[0] == "sp"]

    a = setpoint_fates(7, 0)
    assert a == setpoint_fates(7, 0)
    assert a == setpoint_fates(7, 3)  # wall-clock-driven heartbeats do not change them
    assert a != setpoint_fates(8, 0)


def test_datagram_class_reads_real_frames():
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    step = mav.command_long_encode(1, 1, SIM_STEP, 0, 0.1, 7, 0, 0, 0, 0, 0).pack(mav)
    arm = mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
    hb = mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)
    sp = mav.set_position_target_local_ned_encode(
        100, 1, 1, 1, 3527, 0, 0, 0, 1, 2, 0, 0, 0, 0, 0, 0
    ).pack(mav)
    assert datagram_class(step) == "clock"
    assert datagram_class(arm) == 76
    assert datagram_class(hb) == 0
    assert datagram_class(sp) == 84
    assert datagram_class(b"\x00garbage") == -1


def test_params_map_to_si_and_all_zero_is_inactive():
    assert not ImpairmentParams.from_params(ParamStore()).active
    p = ImpairmentParams.from_params(
        ParamStore({"SIM_LINK_LOSS": 5, "SIM_LINK_LAT_MS": 100, "SIM_LINK_JIT_MS": 20})
    )
    assert p.active and p.loss_pct == 5 and p.latency_s == pytest.approx(0.1)
    assert p.jitter_s == pytest.approx(0.02)
    assert "lost" in LinkImpairment(p, seed=1).summary()


# ---------------------------------------------------------------- over UDP, the real vehicle
def _step(gcs, dt_s: float, seq: float):
    start = len(gcs.received)
    gcs.mav.command_long_send(1, 1, SIM_STEP, 0, dt_s, seq, 0, 0, 0, 0, 0)
    ack = gcs.wait("COMMAND_ACK", 3.0, cond=lambda m: m.command == SIM_STEP)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    msgs = gcs.received[start:-1]
    return ack, msgs


def _boot_ms(msgs) -> list[int]:
    return [m.time_boot_ms for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]


def test_a_repeated_step_sequence_number_is_re_acked_and_never_steps_twice():
    with running_vehicle() as (proc, gcs):
        ack, msgs = _step(gcs, 0.5, 1)
        assert ack.result_param2 == 1 and _boot_ms(msgs)[-1] == 500
        ack, msgs = _step(gcs, 0.5, 1)  # the retry of a step whose ACK was lost
        assert ack.result_param2 == 1 and _boot_ms(msgs) == []  # not stepped
        ack, msgs = _step(gcs, 0.5, 2)
        assert ack.result_param2 == 2 and _boot_ms(msgs)[-1] == 1000
        ack, msgs = _step(gcs, 0.5, 1)  # an older one: a repeat too
        assert ack.result_param2 == 1 and _boot_ms(msgs) == []
        ack, msgs = _step(gcs, 0.5, 0)  # no sequence number (older clients): always steps
        assert ack.result_param2 == 0 and _boot_ms(msgs)[-1] == 1500
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
    line = [ln for ln in out.decode().splitlines() if "link: setpoints received" in ln][-1]
    m = re.search(r"steps executed (\d+), repeats re-ACKed (\d+), last seq (\d+)", line)
    assert m is not None and m.groups() == ("3", "2", "2"), line


def test_an_impaired_vehicle_loses_about_the_share_of_telemetry_it_is_set_to():
    with running_vehicle("--param", "SIM_LINK_LOSS=30", "--seed", "4") as (proc, gcs):
        n_gpi = 0
        for k in range(1, 41):  # 40 x 0.5 s: 200 GLOBAL_POSITION_INT at 10 Hz if none lost
            ack = None
            while ack is None:  # the step or its ACK may be lost: retry the same seq
                gcs.mav.command_long_send(1, 1, SIM_STEP, 0, 0.5, k, 0, 0, 0, 0, 0)
                ack = gcs.wait("COMMAND_ACK", 0.3, cond=lambda m, k=k: m.result_param2 == k)
        n_gpi = sum(m.get_type() == "GLOBAL_POSITION_INT" for m in gcs.received)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
    assert _binomial_ok(200 - n_gpi, 200, 0.3), n_gpi
    line = [ln for ln in out.decode().splitlines() if "link: setpoints received" in ln][-1]
    m = re.search(r"steps executed (\d+), repeats re-ACKed (\d+), last seq (\d+)", line)
    assert m is not None and int(m.group(1)) == 40 == int(m.group(3)), line


def test_a_datagram_of_several_frames_is_split_into_its_frames():
    """The ground station sends a step's setpoint and SIM_STEP in one datagram; over an impaired
    link each frame gets its own fate as when it came alone (the clock class for the SIM_STEP)."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from sim_vehicle.impairment import datagram_class, split_frames

    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    sp = gcs.set_position_target_local_ned_encode(
        100, 1, 1, 1, 3527, 0, 0, 0, 1.0, 2.0, 0.0, 0, 0, 0, 0, 0
    ).pack(gcs)
    step = gcs.command_long_encode(1, 1, 31010, 0, 0.1, 7, 0, 0, 0, 0, 0).pack(gcs)
    pieces = split_frames(sp + step)
    assert pieces == [sp, step]
    assert [datagram_class(p) for p in pieces] == [84, "clock"]
    assert split_frames(step) == [step]  # one frame: as it came
    assert split_frames(sp + step[:-1]) == [sp + step[:-1]]  # a cut frame: one datagram
    assert split_frames(b"\x00junk" + sp) == [b"\x00junk" + sp]
    signer = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    signer.signing.secret_key, signer.signing.sign_outgoing = bytes(32), True
    signed = signer.command_long_encode(1, 1, 31010, 0, 0.1, 8, 0, 0, 0, 0, 0).pack(signer)
    assert split_frames(sp + signed) == [sp, signed]  # the signature's 13 bytes included


def test_over_an_impaired_link_a_steps_ack_goes_out_at_once_and_the_re_acks_after_it():
    """Lockstep over an impaired link: the telemetry the step let through and its ACK leave in
    one datagram as soon as the step is executed, before the vehicle turns to the SIM_STEP's
    other copies; their re-ACKs follow in one datagram of their own."""
    import socket
    import subprocess
    import sys

    from sim_vehicle_harness import free_udp_port

    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(10.0)
    cmd = [sys.executable, "-m", "sim_vehicle", "--out", f"127.0.0.1:{port}", "--clock"]
    cmd += ["lockstep", "--param", "SIM_LINK_LAT_MS=100"]  # impaired; nothing lost
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    parser = mavlink.MAVLink(None)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def frames(data: bytes) -> list:
        return [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]

    try:
        _, vehicle = sock.recvfrom(65535)  # its first heartbeat: where it listens
        copies = 4
        step = b"".join(
            gcs.command_long_encode(1, 1, SIM_STEP, 0, 0.5, 1, 0, 0, 0, 0, 0).pack(gcs)
            for _ in range(copies)
        )
        sock.sendto(step, vehicle)
        with_acks = []
        while sum(len(d) for d in with_acks) < copies:
            msgs = frames(sock.recvfrom(65535)[0])
            acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == SIM_STEP]
            if acks:
                with_acks.append(acks)
                if len(with_acks) == 1:
                    first = msgs
    finally:
        proc.terminate()
        proc.wait(10)
        sock.close()
    assert [len(a) for a in with_acks] == [1, copies - 1]
    assert first[-1].get_type() == "COMMAND_ACK" and first[-1].result_param2 == 1
    assert any(m.get_type() == "GLOBAL_POSITION_INT" for m in first)  # the step's telemetry
    assert all(a.result_param2 == 1 for a in with_acks[1])


def test_before_the_first_step_a_delayed_request_waits_for_the_vehicles_clock():
    """Over a 300 ms link a TIMESYNC sent just before the first SIM_STEP is handled when the
    vehicle's clock reaches 0.3 s (tc1), not at boot whenever the vehicle happened to read its
    socket first; one the ground station leaves waiting without a step still gets through."""
    with running_vehicle("--param", "SIM_LINK_LAT_MS=300") as (proc, gcs):
        gcs.mav.timesync_send(0, 111)
        time.sleep(0.1)  # the vehicle reads it before the step arrives (< HELD_FLUSH_WALL_S)
        for k in range(1, 5):
            _step(gcs, 0.1, k)
        ans = gcs.wait("TIMESYNC", 2.0, cond=lambda m: m.ts1 == 111 and m.tc1 != 0)
        assert ans is not None and ans.tc1 == 300_000_000, ans
        gcs.mav.timesync_send(0, 222)  # no step follows: the vehicle lets it through
        ans = gcs.wait("TIMESYNC", 3.0, cond=lambda m: m.ts1 == 222 and m.tc1 != 0)
        assert ans is not None and ans.tc1 == 400_000_000, ans
