"""CPU per bus sample of the receiver-side link layer (swarm_sitl/bus/link_layer.py).

    python benchmarks/bench_link_layer.py [--samples N]

Offers N state samples (5 senders at 10 Hz each, as a vehicle of the six hears them) to
one LinkLayer per model below and prints the mean CPU time per sample (process time,
best of 5 repetitions), with the bypass (a perfect model: the bus skips the layer; the
cost is one attribute test) for reference. The bus decode and intake are not included:
this is what the link model adds to them.
"""
from __future__ import annotations

import argparse
import json
import os
import time

from swarm_sitl.bus.link_layer import LinkLayer
from swarm_sitl.bus.payload import NeighbourState
from swarm_sitl.sim.radio import LinkModel, LinkParams, NetworkFault

MODELS = {
    "perfect (bypassed)": LinkParams(),
    "loss 0.3": LinkParams(loss=0.3),
    "loss 0.3, latency 0.2 s, jitter 0.05 s": LinkParams(loss=0.3, latency_s=0.2, jitter_s=0.05),
    "range 30 m, shadowing 4 dB, rate 5 Hz": LinkParams(range_m=30.0, shadowing_db=4.0, rate_hz=5.0),
}


def run(params: LinkParams, samples: list[NeighbourState], faults=()) -> float:
    layer = LinkLayer(LinkModel(base=params, seed=1, faults=faults), 1, lambda: (0.0, 0.0, 5.0),
                      lease_s=2.0)
    best = float("inf")
    for _ in range(5):
        t0 = time.process_time()
        for s in samples:
            if layer.bypass:
                continue
            layer.offer(s, s.time_s)
            layer.release(s.time_s)
        best = min(best, (time.process_time() - t0) / len(samples))
    return best


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=20000)
    args = p.parse_args()
    samples = [NeighbourState(2 + k % 5, (k // 5) * 0.1, (float(k % 5) * 5.0, 3.0, 5.0))
               for k in range(args.samples)]
    print(json.dumps({"loadavg_1_5_15": os.getloadavg(), "samples": args.samples,
                      "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}))
    for name, params in MODELS.items():
        print(json.dumps({"model": name, "us_per_sample": round(1e6 * run(params, samples), 2)}))
    split = (NetworkFault("partition", 0.0, 1e9, groups=((1, 2, 3), (4, 5, 6))),)
    print(json.dumps({"model": "scheduled partition 3+3", "us_per_sample":
                      round(1e6 * run(LinkParams(), samples, split), 2)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
