"""Size and CPU of one bus state payload: encode, decode (msgspec, typed), bytes.

    PYTHONPATH=<checkout> python benchmarks/bench_payload.py [--count 100000] [--repeats 5]
    python benchmarks/bench_payload.py --dropout

``--dropout``: what a vehicle publishes as ``position_sigma_m`` (one in-process autopilot,
``[sensors] gnss_noise_m = 0.8``, seed 4) before and during a GPS OFF failure, beside the
steady-state sigma a receiver assumes of a neighbour that reports none.

A six-motor vehicle in FORMATION, as ``vehicles.bus_link.publish_own`` publishes it; with
payload version 2 (``position_sigma_m``) twice: null (exact sensors) and a filter's sigma.
CPU is ``time.process_time`` per call, the median of ``--repeats`` passes of ``--count``
calls. Run it with ``PYTHONPATH`` at two checkouts, alternately (A B A B), to compare
versions; a checkout without the field reports the plain state only.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1]))     # after PYTHONPATH: A/B by checkout
from swarm_sitl.bus.payload import PAYLOAD_VERSION, NeighbourState


def _states() -> dict[str, NeighbourState]:
    base = {"sysid": 3, "time_s": 123.456789, "position_m": (12.345678, -4.567891, 3.0012),
            "velocity_mps": (0.1234, -0.0567, 0.0012), "mode": "formation", "armed": True,
            "active": True, "faulty": False, "motor_failed": (False,) * 6}
    if "position_sigma_m" not in NeighbourState.FIELDS:
        return {"state": NeighbourState(**base)}
    return {"sigma null": NeighbourState(**base),
            "sigma 0.2133": NeighbourState(**base, position_sigma_m=0.21334496281143622)}


def _cpu_us(fn, count: int, repeats: int) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(count):
            fn()
        runs.append((time.process_time() - t0) / count * 1e6)
    return statistics.median(runs)


def dropout() -> dict:
    import tempfile

    from swarm_sitl.common.clock import ManualClock
    from swarm_sitl.scenario import load_scenario
    from swarm_sitl.sim.airframe import load_airframe
    from swarm_sitl.sim.sensor_faults import FailureType, FailureUnit
    from vehicles.autopilot import Autopilot
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dropout.toml"
        path.write_text("[formation]\nrendezvous = [0.0, 0.0]\nradius = 3.0\naltitude = 3.0\n"
                        "[[vehicles]]\nstart = [0.0, 0.0]\n[sensors]\ngnss_noise_m = 0.8\n")
        ap = Autopilot(1, load_airframe("hexa-pnpnpn"), load_scenario(path), ManualClock(), seed=4)
    ap.run_for(5.0, 0.01)
    out = {"assumed_m": round(ap.planning.neighbour_sigma_m, 3),
           "published_m": {"5 s, GNSS": round(ap.neighbour_state_fields()["position_sigma_m"], 3)}}
    ap.failsafes.faults.set(FailureUnit.GPS, FailureType.OFF)
    for seconds in (5.0, 5.0, 20.0):
        ap.run_for(seconds, 0.01)
        out["published_m"][f"GPS OFF + {ap.time_s - 5.0:.0f} s"] = round(
            ap.neighbour_state_fields()["position_sigma_m"], 3)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--count", type=int, default=100_000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--dropout", action="store_true", help="the published sigma in a GPS OFF dropout")
    a = p.parse_args()
    if a.dropout:
        print(json.dumps(dropout()))
        return
    out = {"payload_version": PAYLOAD_VERSION, "count": a.count, "repeats": a.repeats}
    for name, state in _states().items():
        raw = state.encode()
        assert NeighbourState.decode(raw) == state
        out[name] = {"bytes": len(raw),
                     "encode_us": round(_cpu_us(state.encode, a.count, a.repeats), 3),
                     "decode_us": round(_cpu_us(lambda raw=raw: NeighbourState.decode(raw), a.count, a.repeats), 3)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
