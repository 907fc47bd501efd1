"""Lock-step time: the grant protocol, the barrier, the clock, the windowed watch, and the
time master over a real UDP socket on 127.0.0.1 (swarm_sitl.common.lockstep,
swarm_sitl.launch.lockstep, swarm_sitl.launch.window_watch)."""
from __future__ import annotations

import asyncio
import json
import math
import socket

import pytest

from swarm_sitl.common.clock import Clock, LockstepClock, sleep_wall, wall_now
from swarm_sitl.common.lockstep import (MAX_DATAGRAM, Barrier, ProtocolError, decode, encode, window_end,
                                        window_of, window_s)
from swarm_sitl.launch.lockstep import TimeMaster, lockstep_vehicle_argv
from swarm_sitl.launch.window_watch import FormationStart, WindowedStates


# ---------------------------------------------------------------- windows and protocol

def test_window_is_one_bus_period_in_whole_ticks():
    assert window_s(10.0) == pytest.approx(0.1)
    assert window_s(200 / 50) == pytest.approx(0.25)
    assert window_s(1000.0) == pytest.approx(0.01)         # never less than a tick
    assert window_s(3.0) == pytest.approx(0.33)
    with pytest.raises(ValueError):
        window_s(0.0)


def test_window_of_a_published_state_is_the_window_it_ends():
    w = 0.1
    # a state published at the end of window k carries the end time of its last tick,
    # summed tick by tick: 0.1 s may be 0.09999999999999999 or 0.20000000000000004
    for k in (0, 1, 7, 918):
        t = 0.0
        for _ in range(10 * (k + 1)):
            t += 0.01
        assert window_of(t, w) == k
        assert window_of(window_end(k, w), w) == k
    assert window_of(0.09999999999999999, w) == 0 and window_of(0.20000000000000004, w) == 1
    assert window_end(2, 0.1) == 0.3                          # rounded: the same float everywhere


def test_messages_round_trip():
    assert decode(encode("hello", sysid=3)) == {"op": "hello", "sysid": 3}
    assert decode(encode("done", sysid=3, k=5, ticks=60)) == {"op": "done", "sysid": 3, "k": 5, "ticks": 60}
    assert decode(encode("grant", k=5, until_s=0.6, members=[1, 2])) == {
        "op": "grant", "k": 5, "until_s": 0.6, "members": [1, 2]}


@pytest.mark.parametrize("data, field", [
    (b"x" * (MAX_DATAGRAM + 1), "exceeds"),
    (b"\xff\xfe", "not JSON"),
    (b"[" * 2000, "not JSON"),
    (b"[1]", "object"),
    (json.dumps({"op": "stop"}).encode(), "op"),
    (json.dumps({"op": "hello", "sysid": 0}).encode(), "sysid"),
    (json.dumps({"op": "hello", "sysid": True}).encode(), "sysid"),
    (json.dumps({"op": "done", "sysid": 1, "k": -1, "ticks": 0}).encode(), "k"),
    (json.dumps({"op": "done", "sysid": 1, "k": 1}).encode(), "ticks"),
    (json.dumps({"op": "grant", "k": 1, "until_s": "1", "members": []}).encode(), "until_s"),
    (json.dumps({"op": "grant", "k": 1, "until_s": 0.2, "members": [1, 999]}).encode(), "members[]"),
    (json.dumps({"op": "grant", "k": 1, "until_s": 0.2, "members": list(range(300))}).encode(), "members"),
])
def test_bad_datagrams_are_refused_naming_the_field(data, field):
    with pytest.raises(ProtocolError, match=field.replace("[", r"\[").replace("]", r"\]")):
        decode(data)


# ---------------------------------------------------------------- the barrier

def joined(roster=(1, 2, 3), **kw) -> Barrier:
    b = Barrier(list(roster), 0.1, **kw)
    for s in roster:
        assert b.hello(s, 0.0)
    return b


def test_no_window_before_every_member_said_hello():
    b = Barrier([1, 2], 0.1)
    assert b.hello(1, 0.0)
    assert b.ready_at() is None and b.waiting_for() == [2]
    assert not b.hello(9, 0.0)                          # not in the roster
    b.hello(2, 0.0)
    assert b.ready_at() == -math.inf
    assert b.grant(0.0) == {"k": 0, "until_s": 0.1, "members": [1, 2]}


def test_next_window_only_once_every_member_is_done():
    b = joined()
    b.grant(0.0)
    assert b.done(1, 0, 10, 0.01) and b.done(2, 0, 10, 0.01)
    assert b.ready_at() is None and b.waiting_for() == [3]
    assert not b.done(1, 0, 10, 0.02)                  # a repeat is no news
    assert not b.done(3, 1, 10, 0.02)                  # not the window granted
    assert b.done(3, 0, 10, 0.02)
    assert b.grant(0.02)["until_s"] == pytest.approx(0.2)
    assert b.ticks == {1: 10, 2: 10, 3: 10}


def test_cap_paces_grants_in_wall_time():
    b = joined(cap=2.0)                                 # 2 swarm s per wall s: a window per 0.05 s
    b.grant(100.0)
    for s in (1, 2, 3):
        b.done(s, 0, 10, 100.001)
    assert b.ready_at() == pytest.approx(100.05)
    b.grant(100.05)
    for s in (1, 2, 3):
        b.done(s, 1, 20, 100.06)
    assert b.ready_at() == pytest.approx(100.10)


def test_a_silent_member_is_dropped_after_the_timeout_and_the_rest_go_on():
    b = joined(timeout_s=5.0)
    b.grant(0.0)
    b.done(1, 0, 10, 0.1)
    b.done(2, 0, 10, 0.1)
    assert b.expire(4.9) == []
    assert b.expire(5.1) == [3]
    assert "no done for window 0" in b.dropped[3]
    assert b.ready_at() is not None
    assert b.grant(5.1)["members"] == [1, 2]
    assert not b.hello(3, 6.0)                          # dropped for good


def test_no_expiry_while_waiting_for_hellos_and_late_joiners_are_refused():
    b = Barrier([1, 2], 0.1, timeout_s=1.0)
    b.hello(1, 0.0)
    assert b.expire(100.0) == []                       # the master's start timeout decides
    assert b.drop(2, "never came")
    b.grant(100.0)
    assert not b.hello(2, 101.0)
    assert not b.drop(2, "again")


# ---------------------------------------------------------------- the clock

def test_lockstep_clock_moves_only_when_stepped_and_wall_time_is_swarm_time():
    async def main():
        clock = LockstepClock()
        assert isinstance(clock, Clock) and clock.speedup == 1.0
        woke = []

        async def stream():
            await sleep_wall(clock, 1.0)             # a MAVLink stream's "1 s": a swarm second
            woke.append(clock.now())
        task = asyncio.create_task(stream())
        await asyncio.sleep(0.05)                   # wall time passes, swarm time does not
        assert woke == [] and clock.now() == 0.0
        for k in range(10):
            clock.advance_to(window_end(k, 0.1))
            await asyncio.sleep(0)
        await task
        assert woke == [1.0] and wall_now(clock) == 1.0
        clock.advance_to(0.5)                       # never backwards
        assert clock.now() == 1.0
    asyncio.run(main())


# ---------------------------------------------------------------- the windowed watch

class S:
    def __init__(self, sysid, time_s, x=0.0, mode="formation", active=True):
        self.sysid, self.time_s, self.position_m = sysid, time_s, (x, 0.0, 5.0)
        self.mode, self.active = mode, active


def test_formation_start_is_when_the_last_vehicle_entered_formation():
    f = FormationStart([1, 2])
    f.update(S(1, 3.99, mode="takeoff"))
    f.update(S(1, 4.09))
    assert f.at_s is None
    f.update(S(2, 4.19))
    f.update(S(1, 9.0))
    assert f.at_s == 4.19


def test_windows_are_handed_out_complete_and_in_order_whatever_the_poll():
    w = WindowedStates([1, 2], 0.1)
    w.add(S(1, 0.1, x=1.0))
    assert w.complete() == []
    w.add(S(1, 0.2, x=2.0))                           # vehicle 1 a window ahead
    w.add(S(2, 0.1, x=3.0))
    out = w.complete()
    assert [(t, p[1][0], p[2][0]) for t, p, _ in out] == [(0.1, 1.0, 3.0)]
    w.add(S(2, 0.2, x=4.0))
    w.add(S(2, 0.1))                                 # late for a window handed out: ignored
    (t, positions, active), = w.complete()
    assert t == 0.2 and positions[1][0] == 2.0 and positions[2][0] == 4.0 and active == {1: True, 2: True}


def test_a_lost_sample_does_not_stall_the_windows():
    w = WindowedStates([1, 2], 0.1)
    w.add(S(1, 0.1))                                 # vehicle 2's state of window 0 never comes
    w.add(S(1, 0.2))
    w.add(S(2, 0.2))
    assert [round(t, 2) for t, _, _ in w.complete()] == []          # window 0 can still fill
    w.add(S(1, 0.3))
    assert [round(t, 2) for t, _, _ in w.complete()] == [0.1, 0.2]
    assert [round(t, 2) for t, _, _ in w.complete(lost={2})] == [0.3]


# ---------------------------------------------------------------- the master on a real socket

def test_argv_in_lockstep_replaces_the_speedup_and_names_the_master():
    argv = ["python", "-m", "vehicles.process", "--speedup", "inf", "--sysid", "1"]
    assert lockstep_vehicle_argv(argv, ("127.0.0.1", 4000)) == [
        "python", "-m", "vehicles.process", "--speedup", "1", "--sysid", "1", "--lockstep", "127.0.0.1:4000"]


def test_master_grants_over_udp_repeats_a_lost_grant_and_drops_an_exited_vehicle():
    async def main():
        dropped = []
        master = await TimeMaster([1, 2], 0.1, on_drop=lambda s, why: dropped.append(s)).open()
        socks = {}
        for sysid in (1, 2):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            socks[sysid] = s
        loop = asyncio.get_running_loop()

        async def say(sysid, op, **fields):
            socks[sysid].sendto(encode(op, sysid=sysid, **fields), master.address)

        async def grant_of(sysid):
            data = await asyncio.wait_for(loop.sock_recv(socks[sysid], 4096), 5.0)
            return decode(data)
        try:
            await say(1, "hello")
            await say(2, "hello")
            socks[2].sendto(b"{not json", master.address)
            await asyncio.sleep(0.05)
            assert master.barrier.k == -1             # not before start()
            master.start()
            g1, g2 = await grant_of(1), await grant_of(2)
            assert g1 == g2 == {"op": "grant", "k": 0, "until_s": 0.1, "members": [1, 2]}
            assert master.clock.now() == 0.1
            await say(1, "done", k=0, ticks=10)
            await say(2, "done", k=0, ticks=10)
            assert (await grant_of(1))["k"] == 1
            assert (await grant_of(2))["k"] == 1      # vehicle 2 "missed" it: ...
            await say(2, "done", k=0, ticks=10)       # ... it repeats its done of window 0
            assert (await grant_of(2))["k"] == 1      # and gets window 1 again
            master.drop(2, "its process exited")
            await say(1, "done", k=1, ticks=20)
            g = await grant_of(1)
            assert g["k"] == 2 and g["members"] == [1] and dropped == [2]
            assert master.report()["bad_datagrams"] == 1
            assert master.report()["dropped"] == {"2": "its process exited"}
        finally:
            master.close()
            for s in socks.values():
                s.close()
    asyncio.run(main())


def test_up_takes_speedup_max_as_lockstep_and_refuses_nonsense():
    import argparse
    from swarm_sitl.launch.lockstep import lockstep_asked, speedup_label
    from swarm_sitl.launch.options import add_up_arguments
    parser = argparse.ArgumentParser()
    add_up_arguments(parser)
    fast = parser.parse_args(["--speedup", "max"])
    assert lockstep_asked(fast) and speedup_label(fast) == "max"
    capped = parser.parse_args(["--lockstep", "--speedup", "4"])
    assert lockstep_asked(capped) and speedup_label(capped) == 4.0
    assert not lockstep_asked(parser.parse_args(["--speedup", "20"]))
    for bad in ("0", "-1", "fast", "nan"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--speedup", bad])


def test_master_drops_a_vehicle_that_never_says_hello_and_starts_without_it():
    async def main():
        dropped = []
        master = await TimeMaster([1, 2], 0.1, start_timeout_s=0.3,
                                  on_drop=lambda s, why: dropped.append((s, why))).open()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        try:
            sock.sendto(encode("hello", sysid=1), master.address)
            master.start()
            data = await asyncio.wait_for(asyncio.get_running_loop().sock_recv(sock, 4096), 5.0)
            assert decode(data) == {"op": "grant", "k": 0, "until_s": 0.1, "members": [1]}
            assert dropped == [(2, "no hello within 0.3 wall s")]
        finally:
            master.close()
            sock.close()
    asyncio.run(main())
