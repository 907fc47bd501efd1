"""MAVSDK-Python examples/geofence.py: an inclusion polygon of +-0.0001 deg around home,
uploaded; then (not in the example) cleared again so later flows fly freely."""
import asyncio

from _common import connect, main, say
from mavsdk import System
from mavsdk.geofence import FenceType, GeofenceData, Point, Polygon


async def run():
    drone = System()
    await connect(drone)
    say("fetching home")
    async for terrain_info in drone.telemetry.home():
        latitude = terrain_info.latitude_deg
        longitude = terrain_info.longitude_deg
        break
    await asyncio.sleep(1)
    p1 = Point(latitude - 0.0001, longitude - 0.0001)
    p2 = Point(latitude + 0.0001, longitude - 0.0001)
    p3 = Point(latitude + 0.0001, longitude + 0.0001)
    p4 = Point(latitude - 0.0001, longitude + 0.0001)
    polygon = Polygon([p1, p2, p3, p4], FenceType.INCLUSION)
    say("uploading geofence")
    await drone.geofence.upload_geofence(GeofenceData([polygon], []))
    say("geofence uploaded")
    await drone.geofence.clear_geofence()
    say("geofence cleared")


if __name__ == "__main__":
    main(run)
