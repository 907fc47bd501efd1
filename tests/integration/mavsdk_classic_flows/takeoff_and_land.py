"""MAVSDK-Python examples/takeoff_and_land.py: arm, takeoff, land."""
from _common import arm_and_take_off, connect, landed, main, say
from mavsdk import System


async def run():
    drone = System()
    await connect(drone)
    await arm_and_take_off(drone)
    say("landing")
    await drone.action.land()
    await landed(drone)


if __name__ == "__main__":
    main(run)
