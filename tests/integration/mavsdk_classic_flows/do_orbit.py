"""MAVSDK-Python examples/do_orbit.py: take off, orbit (radius 10 m, 2 m/s, front to the
centre) around the example's point 10 m above the start, then RTL. Checks the vehicle
flies on the circle."""
import math

from _common import FlowFailed, arm_and_take_off, connect, first, landed, main, say
from mavsdk import System
from mavsdk.action import ActionError, OrbitYawBehavior

CENTRE = (47.398036222362471, 8.5450146439425509)


def distance_m(lat, lon):
    north = math.radians(lat - CENTRE[0]) * 6371000.0
    east = math.radians(lon - CENTRE[1]) * 6371000.0 * math.cos(math.radians(CENTRE[0]))
    return math.hypot(north, east)


async def run():
    drone = System()
    await connect(drone)
    position = await drone.telemetry.position().__anext__()
    orbit_height = position.absolute_altitude_m + 10
    yaw_behavior = OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER
    await arm_and_take_off(drone)
    say("do orbit")
    try:
        await drone.action.do_orbit(radius_m=10, velocity_ms=2, yaw_behavior=yaw_behavior,
                                    latitude_deg=CENTRE[0], longitude_deg=CENTRE[1],
                                    absolute_altitude_m=orbit_height)
    except ActionError as exc:              # refused: come down before saying so
        say("refused", reason=str(exc))
        await drone.action.land()
        await landed(drone)
        raise FlowFailed(f"do_orbit refused: {exc}") from None
    on_circle = await first(drone.telemetry.position(),
                            lambda p: abs(distance_m(p.latitude_deg, p.longitude_deg) - 10) < 1.0
                            and abs(p.absolute_altitude_m - orbit_height) < 1.0, 120, "position on the orbit")
    say("on the orbit", radius_m=round(distance_m(on_circle.latitude_deg, on_circle.longitude_deg), 2))
    await drone.action.return_to_launch()
    say("returning")
    await landed(drone, 180)


if __name__ == "__main__":
    main(run)
