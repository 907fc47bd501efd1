"""MAVSDK-Python examples/failure_injection.py: enable failure injection (SYS_FAILURE_EN),
take off, inject a GPS failure (OFF) in flight. Checks that the vehicle accepts it and
answers with its GPS failsafe (PX4: AUTO.LAND) and comes down. Then (beyond the
example) the GPS is set OK again, since the next flow flies the same vehicle."""
from _common import arm_and_take_off, connect, first, landed, main, say
from mavsdk import System
from mavsdk.failure import FailureType, FailureUnit
from mavsdk.telemetry import FlightMode


async def run():
    drone = System()
    await connect(drone)
    await drone.param.set_param_int("SYS_FAILURE_EN", 1)
    say("failure injection enabled")
    await arm_and_take_off(drone)
    say("injecting GPS failure")
    await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
    say("injected")
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.LAND, 30, "flight mode LAND")
    say("failsafe LAND")
    await landed(drone, 120)
    await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)   # not the example's:
    say("gps restored")                                                   # later flows need GPS


if __name__ == "__main__":
    main(run)
