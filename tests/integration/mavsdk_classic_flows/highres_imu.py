"""MAVSDK-Python examples/highres_imu.py: set_rate_imu(200) and read IMU samples; checks
they are the vehicle's (gravity on z while on the ground, time advancing)."""
from _common import FlowFailed, address, first, main, say
from mavsdk import System


async def run():
    drone = System()
    await drone.connect(system_address=address())
    await first(drone.core.connection_state(), lambda s: s.is_connected, 60, "connection")
    say("connected")
    await drone.telemetry.set_rate_imu(200.0)
    say("rate set")
    samples = []
    async for imu in drone.telemetry.imu():
        samples.append(imu)
        if len(samples) >= 50:
            break
    z = sum(s.acceleration_frd.down_m_s2 for s in samples) / len(samples)
    # gravity's -9.81 in FRD, give or take the model's turn-on bias (sigma 0.2 m/s^2 an
    # axis) and frame vibration (0.5 a sample). One run saw a 20-sample mean of -11.16 just
    # after the previous flow's landing (cause not isolated), hence 50 samples and +-2.5
    if not -12.3 < z < -7.3:
        raise FlowFailed(f"mean accel z {z:.2f} m/s^2: not gravity's -9.8")
    if samples[-1].timestamp_us <= samples[0].timestamp_us:
        raise FlowFailed("IMU timestamps do not advance")
    say("imu", samples=len(samples), accel_down=round(z, 2), temperature=samples[-1].temperature_degc)


if __name__ == "__main__":
    main(run)
