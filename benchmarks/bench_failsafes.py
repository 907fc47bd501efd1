"""CPU cost of the battery model and the failure monitors (issue 12, item 5).

``vehicles.autopilot.failsafes.Failsafes.step`` runs every autopilot tick (100 Hz). With
nothing injected the sensor checks are skipped, and only the battery is stepped. With a
fault injected, every sensor is checked each tick. This prints the CPU time per call in
both cases, and the whole tick for scale, on a vehicle hovering at 3 m.

Run: ``PYTHONPATH=. python benchmarks/bench_failsafes.py [--calls N]``.
"""
from __future__ import annotations

import argparse
import time

from swarm_sitl.common.vehicle_api import FlightMode
from swarm_sitl.sim.airframe import load_airframe
from vehicles.autopilot import Autopilot


def hovering() -> Autopilot:
    ap = Autopilot(1, load_airframe("hexa-pnpnpn"))
    ap.arm()
    ap.takeoff(3.0)
    ap.run_for(8.0, until=lambda a: a.mode is FlightMode.HOLD)
    return ap


def per_call_us(fn, calls: int) -> float:
    t0 = time.process_time()
    for _ in range(calls):
        fn()
    return (time.process_time() - t0) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000)
    calls = parser.parse_args().calls
    ap = hovering()
    healthy = per_call_us(lambda: ap.failsafes.step(0.01), calls)
    tick = per_call_us(lambda: ap.tick(ap.time_s, 0.01), calls)
    ap = hovering()
    ap.params.set("COM_SENSFAIL_ACT", 1)          # warn only: it keeps hovering
    ap.inject_failure(3, 4, 20.0)                 # baro WRONG: every sensor now checked
    faulty = per_call_us(lambda: ap.failsafes.step(0.01), calls)
    print(f"Failsafes.step, nothing injected: {healthy:.1f} us/call")
    print(f"Failsafes.step, a fault injected: {faulty:.1f} us/call")
    print(f"Autopilot.tick (hover, all parts): {tick:.1f} us/call")


if __name__ == "__main__":
    main()
