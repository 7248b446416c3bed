"""A scripted highD-format recording: planted cut-ins with known parameters, and distractors that are no cut-ins.

Each event has its own time window on a 3 + 3 lane road (lanes 3.75 m wide); vehicles appear only while on the
420 m segment. A planted cut-in: the ego keeps its lane at constant speed, the other vehicle at constant speed
moves laterally at constant speed from its lane centre to the ego's lane centre. Its known parameters are taken
in continuous time at t1* (the instant its centre is 0.375 m from the old lane centre): ego_speed, cutin_speed,
lateral_speed as set, distance = the bumper gap at t1*. The extraction sees frames (25 Hz), so its t1 is up to one
frame earlier: the distance it finds differs by at most |cutin_speed - ego_speed| / 25 [m].

Distractors: a vehicle with two lane changes (out and back), an ego that itself changes lane during the cut-in,
and a lane change with nobody behind in the new lane; plus lane-keeping background traffic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from envs.params import PARAM_NAMES
from scenario_risk.data.highd_format import Trajectory

FRAME_RATE = 25.0
SEGMENT_M = 420.0
LANE_M = 3.75
UPPER = np.array([8.5, 8.5 + LANE_M, 8.5 + 2 * LANE_M, 8.5 + 3 * LANE_M])
LOWER = np.array([23.5, 23.5 + LANE_M, 23.5 + 2 * LANE_M, 23.5 + 3 * LANE_M])
WINDOW_S = 30.0
"""Duration of one event's time window [s]; every vehicle (>= 19 m/s) crosses the segment in less."""
T1_IN_WINDOW_S = 7.0
EGO_ALONG_AT_T1_M = 60.0
TRUCK = (16.0, 2.5)
CAR = (4.5, 1.9)


def lane_centre(direction: int, lane: int) -> float:
    """y [m] of lane 0, 1, 2 of a direction, counted from the median (lane 0: the fast lane next to it)."""
    if direction == 2:
        return float(LOWER[0] + (lane + 0.5) * LANE_M)
    return float(UPPER[-1] - (lane + 0.5) * LANE_M)


@dataclass
class _Builder:
    next_id: int = 1

    def vehicle(self, window: int, direction: int, along_t1: float, speed: float, y_of_t, size=CAR,
                cls: str = "Car", phase: float = 0.0) -> Trajectory | None:  # fmt: skip
        """A vehicle of one event: along-road position at t1* [m], constant speed, lateral path y_of_t(t).

        phase [s] shifts t1* off the frame grid, so that the extraction's t1 frame comes before t1*."""
        t0 = window * WINDOW_S + phase
        frames = np.arange(int(np.ceil(t0 * FRAME_RATE)) + 1, int((t0 + WINDOW_S) * FRAME_RATE) + 1)
        t = frames / FRAME_RATE
        t1 = t0 + T1_IN_WINDOW_S
        along = along_t1 + speed * (t - t1)
        keep = (along - size[0] / 2 >= 0) & (along + size[0] / 2 <= SEGMENT_M)
        if keep.sum() < 2:
            return None
        frames, t, along = frames[keep], t[keep], along[keep]
        y = y_of_t(t - t1)
        vy = np.gradient(y) * FRAME_RATE
        sign = 1.0 if direction == 2 else -1.0
        x = along if direction == 2 else SEGMENT_M - along
        vid = self.next_id
        self.next_id += 1
        return Trajectory(vid, frames, x, y, np.full(len(t), sign * speed), vy, size[0], size[1], cls)


def _lateral_path(y_from: float, y_to: float, v_lat: float, t_start: float):
    """y(t) [m]: at y_from until t_start [s], then at v_lat [m/s] towards y_to, then at y_to."""

    def path(t: np.ndarray) -> np.ndarray:
        step = np.clip(v_lat * (t - t_start), 0.0, abs(y_to - y_from))
        return y_from + np.sign(y_to - y_from) * step

    return path


def _constant(y: float):
    return lambda t: np.full(np.shape(t), y)


def _there_and_back(y_from: float, y_to: float, v_lat: float, t_out: float, t_back: float):
    out, back = _lateral_path(y_from, y_to, v_lat, t_out), _lateral_path(y_to, y_from, v_lat, t_back)
    return lambda t: np.where(t < t_back, out(t), back(t))


def planted_parameters(rng: np.random.Generator, n: int) -> pd.DataFrame:
    """n cut-ins: speeds [m/s], lateral speed [m/s], gap [m], direction, lanes, truck flag; |dv| < 4.5 m/s."""
    ego = rng.uniform(20.0, 32.0, n)
    dv = rng.uniform(-4.5, 4.5, n)
    return pd.DataFrame({
        "ego_speed": ego, "cutin_speed": np.maximum(ego + dv, 19.0),
        "lateral_speed": rng.uniform(0.4, 1.8, n), "distance": rng.uniform(5.0, 45.0, n),
        "direction": np.where(np.arange(n) % 2 == 0, 2, 1),
        "from_left": rng.random(n) < 0.5, "truck": np.arange(n) % 4 == 3,
        "phase": rng.uniform(0.001, 0.039, n),
    })  # fmt: skip


def scripted_recording(seed: int = 0, n_planted: int = 12) -> tuple[list[Trajectory], pd.DataFrame, list[int]]:
    """Vehicles of the scripted recording, the planted cut-ins (PARAM_NAMES + vehicle_id, ego_id, direction,
    truck), and the ids of distractor vehicles (none of which may be extracted as a cut-in vehicle)."""
    rng = np.random.default_rng(seed)
    b = _Builder()
    vehicles: list[Trajectory] = []
    planted = planted_parameters(rng, n_planted)
    truth = []
    distractors: list[int] = []

    def add(v: Trajectory | None) -> Trajectory:
        assert v is not None, "scripted vehicle never on the segment"
        vehicles.append(v)
        return v

    for k, p in planted.iterrows():
        window, direction = k // 2, int(p.direction)
        y_new = lane_centre(direction, 1)
        y_old = lane_centre(direction, 0 if p.from_left else 2)
        size, cls = (TRUCK, "Truck") if p.truck else (CAR, "Car")
        # the manoeuvre starts 0.375 m of lateral travel before t1* = 0
        path = _lateral_path(y_old, y_new, p.lateral_speed, -0.375 / p.lateral_speed)
        ego = add(b.vehicle(window, direction, EGO_ALONG_AT_T1_M, p.ego_speed, _constant(y_new), phase=p.phase))
        along_c = EGO_ALONG_AT_T1_M + CAR[0] / 2 + p.distance + size[0] / 2
        cut = add(b.vehicle(window, direction, along_c, p.cutin_speed, path, size, cls, phase=p.phase))
        # background: a lane keeper far ahead in the lane the cut-in vehicle does not use
        other = 2 if p.from_left else 0
        y_other = _constant(lane_centre(direction, other))
        add(b.vehicle(window, direction, along_c + 60.0, p.ego_speed, y_other, phase=p.phase))
        truth.append({**{n: float(p[n]) for n in PARAM_NAMES}, "vehicle_id": cut.vehicle_id,
                      "ego_id": ego.vehicle_id, "direction": direction, "truck": bool(p.truck)})  # fmt: skip

    window = (n_planted + 1) // 2
    for direction in (1, 2):
        y0, y1, y2 = (lane_centre(direction, lane) for lane in range(3))
        # 1. two lane changes, with a follower in the middle lane
        add(b.vehicle(window, direction, EGO_ALONG_AT_T1_M, 25.0, _constant(y1)))
        v = add(b.vehicle(window, direction, EGO_ALONG_AT_T1_M + 25.0, 26.0, _there_and_back(y0, y1, 1.0, -0.4, 5.0)))
        distractors.append(v.vehicle_id)
        # 2. the ego changes lane (middle -> right) while the other vehicle cuts in (left -> middle)
        w = window + 1
        e = add(b.vehicle(w, direction, EGO_ALONG_AT_T1_M, 25.0, _lateral_path(y1, y2, 1.0, 0.5)))
        v = add(b.vehicle(w, direction, EGO_ALONG_AT_T1_M + 20.0, 26.0, _lateral_path(y0, y1, 0.8, -0.47)))
        distractors += [e.vehicle_id, v.vehicle_id]
        # 3. a lane change into an empty lane (a lane keeper in the other lane, behind)
        w = window + 2
        add(b.vehicle(w, direction, EGO_ALONG_AT_T1_M, 25.0, _constant(y2)))
        v = add(b.vehicle(w, direction, EGO_ALONG_AT_T1_M + 20.0, 26.0, _lateral_path(y0, y1, 0.8, -0.47)))
        distractors.append(v.vehicle_id)
    return vehicles, pd.DataFrame(truth), distractors
