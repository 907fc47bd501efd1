"""CPU (process_time) of location errors in the vehicle (issue 13 items 3-5):

    python benchmarks/bench_estimation.py

A hovering vehicle per simulated second with exact position (the default) and with the
GNSS + IMU estimator ([sensors] gnss_noise_m = 1, gnss_bias_m = 0.5), and the filter's
own predict / correct cost."""
import tempfile
import time
from pathlib import Path

from swarm_sitl.common.clock import ManualClock
from swarm_sitl.fcs.estimator import EstimatorParams, PositionEstimator
from swarm_sitl.scenario import load_scenario
from swarm_sitl.sim.airframe import load_airframe
from vehicles.autopilot import Autopilot

af = load_airframe("hexa-pnpnpn")
tmp = Path(tempfile.mkdtemp())


def scenario(sensors: str):
    path = tmp / f"s{len(sensors)}.toml"
    path.write_text("[formation]\nrendezvous = [0.0, 0.0]\nradius = 0.0\naltitude = 3.0\n"
                    "[[vehicles]]\nstart = [0.0, 0.0]\n" + (f"[sensors]\n{sensors}\n" if sensors else ""))
    return load_scenario(path)


def per_sim_second(ap, seconds, dt=0.01):
    t = ap.time_s
    c = time.process_time()
    for _ in range(int(seconds / dt)):
        ap.tick(t, dt)
        t += dt
    return (time.process_time() - c) / seconds * 1e3


for name, sensors in (("exact position", ""), ("GNSS + IMU estimate", "gnss_noise_m = 1.0\ngnss_bias_m = 0.5")):
    ap = Autopilot(1, af, scenario(sensors), ManualClock(), manual=True)
    ap.arm()
    ap.takeoff(3.0)
    per_sim_second(ap, 8)
    print(f"hover, {name:22s} {per_sim_second(ap, 30):6.2f} ms CPU / sim s")

est = PositionEstimator(EstimatorParams(gnss_noise_m=1.0, gnss_bias_m=0.5))
n = 100_000
c = time.process_time()
for _ in range(n):
    est.predict(0.01, (0.1, -0.1), 0.5)
print(f"predict                 {(time.process_time() - c) / n * 1e6:6.2f} us")
c = time.process_time()
for _ in range(n // 10):
    est.predict(0.1, (0.0, 0.0), 0.5)
    est.correct((0.0, 0.0))
print(f"predict + correct       {(time.process_time() - c) / (n // 10) * 1e6:6.2f} us")
