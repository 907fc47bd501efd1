"""MAVSDK-Python examples/mission.py: upload three waypoints (RTL after the mission),
arm, start the mission, wait for the landing; checks every item was reached."""
from _common import FlowFailed, connect, first, landed, main, say
from mavsdk import System
from mavsdk.mission import MissionItem, MissionPlan


def item(lat, lon):
    nan = float("nan")
    return MissionItem(lat, lon, 25, 10, True, nan, nan, MissionItem.CameraAction.NONE,
                       nan, nan, nan, nan, nan, MissionItem.VehicleAction.NONE)


async def run():
    drone = System()
    await connect(drone)
    mission_items = [item(47.398039859999997, 8.5455725400000002),
                     item(47.398036222362471, 8.5450146439425509),
                     item(47.397825620791885, 8.5450092830163271)]
    mission_plan = MissionPlan(mission_items)
    await drone.mission.set_return_to_launch_after_mission(True)
    say("uploading mission")
    await drone.mission.upload_mission(mission_plan)
    downloaded = await drone.mission.download_mission()
    if len(downloaded.mission_items) != 3:
        raise FlowFailed(f"downloaded {len(downloaded.mission_items)} items, uploaded 3")
    say("arming")
    await drone.action.arm()
    say("starting mission")
    await drone.mission.start_mission()
    progress = await first(drone.mission.mission_progress(), lambda p: p.current == p.total and p.total == 3,
                           180, "mission progress 3/3")
    say("mission finished", current=progress.current, total=progress.total)
    await landed(drone, 180)
    await drone.mission.clear_mission()


if __name__ == "__main__":
    main(run)
