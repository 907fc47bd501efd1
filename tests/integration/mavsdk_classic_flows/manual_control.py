"""MAVSDK-Python examples/manual_control.py: input first, arm, takeoff, input again,
start_position_control, then the example's stick inputs (each in turn, not at random, for a
few seconds). Then the inputs stop: the RC-loss failsafe (NAV_RCL_ACT, RTL by default)
brings the vehicle home and down."""
import asyncio

from _common import arm_and_take_off, connect, first, landed, main, say
from mavsdk import System
from mavsdk.telemetry import FlightMode

manual_inputs = [
    [0, 0, 0.5, 0],  # no movement
    [-1, 0, 0.5, 0],  # minimum roll
    [1, 0, 0.5, 0],  # maximum roll
    [0, -1, 0.5, 0],  # minimum pitch
    [0, 1, 0.5, 0],  # maximum pitch
    [0, 0, 0.5, -1],  # minimum yaw
    [0, 0, 0.5, 1],  # maximum yaw
    [0, 0, 1, 0],  # max throttle
    [0, 0, 0, 0],  # minimum throttle
]


async def run():
    drone = System()
    await connect(drone)
    await drone.manual_control.set_manual_control_input(float(0), float(0), 0.5, float(0))
    await arm_and_take_off(drone)
    await drone.manual_control.set_manual_control_input(float(0), float(0), 0.5, float(0))
    say("starting manual control")
    await drone.manual_control.start_position_control()
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.POSCTL, 10, "flight mode POSCTL")
    for roll, pitch, throttle, yaw in manual_inputs[:-1]:      # not the last: no descent to the ground
        for _ in range(5):
            await drone.manual_control.set_manual_control_input(float(pitch), float(roll), float(throttle), float(yaw))
            await asyncio.sleep(0.1)
    say("inputs sent; stopping them")
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH, 20,
                "RTL after manual control loss")
    say("failsafe RTL")
    await landed(drone, 180)


if __name__ == "__main__":
    main(run)
