"""Multi-lane highway-env traffic (IDM car following, MOBIL lane changes) exported as a highD recording.

Vehicles start spread over a long straight road with mixed desired speeds, so faster ones overtake with MOBIL;
the simulation runs at the highD frame rate (25 Hz) without rendering, and the vehicles are recorded while on a
420 m segment. The traffic drives towards +x (highD's lower half, drivingDirection 2); `mirrored=True` adds the
same traffic mirrored into the upper half (towards -x, new ids), whose cut-ins must come out identical.
"""

from __future__ import annotations

import numpy as np

from scenario_risk.data.highd_format import Trajectory

FRAME_RATE = 25.0
SEGMENT_M = 420.0
LANE_M = 4.0  # highway-env's StraightLane.DEFAULT_WIDTH
LANES = 3
UPPER = 8.0 + LANE_M * np.arange(LANES + 1)
LOWER = UPPER[-1] + 6.0 + LANE_M * np.arange(LANES + 1)


def simulate_traffic(seed: int = 0, n_vehicles: int = 27, duration_s: float = 40.0, segment_start_m: float = 500.0,
                     road_m: float = 2500.0) -> list[dict]:  # fmt: skip
    """Run highway-env traffic; returns per vehicle its samples on the segment: frames, x, y (centre, segment
    axes: x from the segment start, y from the first lane centre), vx, vy [m/s]; only vehicles seen twice."""
    from highway_env.road.road import Road, RoadNetwork
    from highway_env.vehicle.behavior import IDMVehicle

    rng = np.random.default_rng(seed)
    road = Road(network=RoadNetwork.straight_road_network(lanes=LANES, length=road_m, speed_limit=40.0),
                np_random=np.random.RandomState(seed), record_history=False)  # fmt: skip
    spacing = segment_start_m / (n_vehicles / LANES)
    vehicles = []
    for k in range(n_vehicles):
        lane = k % LANES
        x = (k // LANES) * spacing + rng.uniform(0.0, 0.5 * spacing)
        target = rng.uniform(20.0, 34.0)
        lane_obj = road.network.get_lane(("0", "1", lane))
        v = IDMVehicle(road, lane_obj.position(x, 0.0), heading=0.0, speed=target * 0.9, target_speed=target)
        v.enable_lane_change = True
        v.LANE_CHANGE_MIN_ACC_GAIN = 0.05  # [m/s^2] eager MOBIL: more lane changes in a short recording
        road.vehicles.append(v)
        vehicles.append(v)
    dt = 1.0 / FRAME_RATE
    samples: dict[int, list] = {k: [] for k in range(n_vehicles)}
    n_steps = int(duration_s * FRAME_RATE)
    for step in range(n_steps):
        road.act()
        road.step(dt)
        for k, v in enumerate(vehicles):
            x = v.position[0] - segment_start_m
            half = v.LENGTH / 2
            if 0.0 <= x - half and x + half <= SEGMENT_M:
                vel = v.velocity
                samples[k].append((step + 1, x, v.position[1], vel[0], vel[1]))
    out = []
    for k, rows in samples.items():
        if len(rows) >= 2:
            a = np.array(rows)
            frames = a[:, 0].astype(np.int64)
            if np.any(np.diff(frames) != 1):
                continue  # left and re-entered the segment (cannot happen driving forwards; guard anyway)
            out.append({"frames": frames, "x": a[:, 1], "y": a[:, 2], "vx": a[:, 3], "vy": a[:, 4],
                        "length": vehicles[k].LENGTH, "width": vehicles[k].WIDTH})  # fmt: skip
    return out


def to_trajectories(traffic: list[dict], mirrored: bool = False) -> list[Trajectory]:
    """highD trajectories of the traffic in the lower half (ids 1..n), plus the mirrored upper half if asked."""
    result = []
    for k, t in enumerate(traffic):
        y = LOWER[0] + LANE_M / 2 + t["y"]
        result.append(Trajectory(k + 1, t["frames"], t["x"], y, t["vx"], t["vy"], t["length"], t["width"]))
    if mirrored:
        offset = len(traffic)
        for k, t in enumerate(traffic):
            y = UPPER[-1] - LANE_M / 2 - t["y"]
            result.append(Trajectory(offset + k + 1, t["frames"], SEGMENT_M - t["x"], y, -t["vx"], -t["vy"],
                                     t["length"], t["width"]))  # fmt: skip
    return result
