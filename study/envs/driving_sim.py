"""The two scripted driving scenarios on highway-env roads, driven by the styled controller.

Everything here is fixed; only the style (max speed, min gap) changes a trajectory:

* ``highway``: the auto car starts at x = 0 (centre) at ``LEAD_SPEED_KMH``; the lead car starts
  ``HIGHWAY_START_GAP_M`` ahead (bumper to bumper) and keeps ``LEAD_SPEED_KMH``. The auto car
  accelerates to its max speed on the empty road ahead, cruises, then brakes along its braking curve
  and follows the lead car at the commanded gap. The start gap is sized so that even at 100 km/h the
  auto car cruises at its max speed for several seconds before it has to brake, and so that even at
  40 km/h it settles at its gap well before the end.
* ``intersection``: the auto car starts at rest with its front bumper ``INTERSECTION_APPROACH_M``
  south of the near side of a car in the crossing lane, rolls up at no more than ``APPROACH_SPEED_KMH`` and stops
  with its front bumper at the commanded gap from the crossing car's path (the near side of a car in
  the crossing lane). The crossing car drives east at a constant ``CROSS_SPEED_KMH`` and passes in
  front of the waiting car around ``CROSS_ARRIVAL_S``. Once its rear is ``GO_CLEARANCE_M`` plus the
  commanded gap past the auto car's right side, the auto car crosses and accelerates to its max
  speed (so the distance never drops below the gap while it pulls away).

Physics runs at ``SIM_DT_S`` with highway-env's ``Vehicle.step`` (kinematic bicycle, zero
steering) and ``Road.step`` collision checks; every ``SUBSTEPS``-th state is recorded.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from study.envs.driving_control import longitudinal_accel
from study.envs.driving_scene import (
    CAR_LENGTH_M,
    CAR_WIDTH_M,
    DT_S,
    FT_TO_M,
    HEADINGS_RAD,
    KMH_TO_MS,
    LANE_WIDTH_M,
    N_STEPS,
    check_style,
    check_task,
)

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # highway_env imports pygame

SIM_DT_S = 0.05
SUBSTEPS = int(round(DT_S / SIM_DT_S))

LEAD_SPEED_KMH = 15.0
HIGHWAY_START_GAP_M = 270.0
HIGHWAY_LENGTH_M = 1000.0

APPROACH_SPEED_KMH = 30.0
INTERSECTION_APPROACH_M = 32.0  # auto front bumper to the crossing car's near side, at start
CROSS_SPEED_KMH = 40.0
CROSS_ARRIVAL_S = 11.0  # when the crossing car's front reaches the auto car's lane (x = -1 m)
GO_CLEARANCE_M = 1.0
ROAD_HALF_LENGTH_M = 800.0

# Auto car's lane centre x (northbound) and the crossing car's lane centre y (eastbound).
AUTO_LANE_X_M = 0.0
CROSS_LANE_Y_M = 0.0
# Front bumper y of the auto car at which the gap to the crossing path is zero.
CROSS_NEAR_SIDE_Y_M = CROSS_LANE_Y_M - CAR_WIDTH_M / 2
AUTO_START_Y_M = CROSS_NEAR_SIDE_Y_M - INTERSECTION_APPROACH_M - CAR_LENGTH_M / 2
CROSS_START_X_M = (AUTO_LANE_X_M - CAR_WIDTH_M / 2) - CAR_LENGTH_M / 2 - CROSS_SPEED_KMH * KMH_TO_MS * CROSS_ARRIVAL_S


@dataclass(frozen=True)
class DrivingTrajectory:
    """One styled drive: ``states`` (T, 4) ``[x_auto, y_auto, x_other, y_other]`` in metres, every
    ``dt`` seconds, commanded with ``speed_kmh`` and ``gap_ft`` in ``task``; ``seed`` as given."""

    states: np.ndarray
    dt: float
    task: str
    speed_kmh: float
    gap_ft: float
    seed: int = 0


@lru_cache(maxsize=1)
def _vehicle_class():
    """highway-env's kinematic ``Vehicle``, kept exactly on the centre line of the lane it starts in.

    Neither car ever changes lane, so the per-step closest-lane search of ``on_state_update``
    (three quarters of the simulation time) is skipped, and the lateral coordinate is pinned to its
    start value (``cos(pi/2)`` would otherwise drift it by 1e-14 m); the kinematics along the lane
    are unchanged.
    """
    from highway_env.vehicle.kinematics import Vehicle

    class LaneKeepingVehicle(Vehicle):
        def __init__(self, road, position, heading: float = 0.0, speed: float = 0.0) -> None:
            super().__init__(road, position, heading, speed)
            self._lateral_axis = 1 if abs(np.cos(heading)) > 0.5 else 0
            self._lateral_value = float(self.position[self._lateral_axis])

        def on_state_update(self) -> None:
            self.position[self._lateral_axis] = self._lateral_value

    return LaneKeepingVehicle


def _highway_road():
    from highway_env.road.road import Road, RoadNetwork

    Vehicle = _vehicle_class()

    net = RoadNetwork.straight_road_network(
        lanes=2, start=-50.0, length=HIGHWAY_LENGTH_M, speed_limit=100 * KMH_TO_MS
    )
    road = Road(network=net, np_random=np.random.RandomState(0))
    lead_speed = LEAD_SPEED_KMH * KMH_TO_MS
    auto = Vehicle(road, [0.0, 0.0], heading=HEADINGS_RAD["highway"][0], speed=lead_speed)
    other = Vehicle(
        road, [HIGHWAY_START_GAP_M + CAR_LENGTH_M, 0.0], HEADINGS_RAD["highway"][1], lead_speed
    )
    return road, auto, other


def intersection_network():
    """highway-env road network of the crossing: a two-way north-south and east-west road."""
    from highway_env.road.lane import LineType, StraightLane
    from highway_env.road.road import RoadNetwork

    net = RoadNetwork()
    c, s = LineType.CONTINUOUS, LineType.STRIPED
    far, w = ROAD_HALF_LENGTH_M, LANE_WIDTH_M
    x0, y0 = AUTO_LANE_X_M, CROSS_LANE_Y_M
    lanes = {
        ("s", "n"): StraightLane([x0, -far], [x0, far], line_types=(s, c)),
        ("n", "s"): StraightLane([x0 - w, far], [x0 - w, -far], line_types=(s, c)),
        ("w", "e"): StraightLane([-far, y0], [far, y0], line_types=(s, c)),
        ("e", "w"): StraightLane([far, y0 + w], [-far, y0 + w], line_types=(s, c)),
    }
    for (a, b), lane in lanes.items():
        lane.speed_limit = 100 * KMH_TO_MS
        net.add_lane(a, b, lane)
    return net


def _intersection_road():
    from highway_env.road.road import Road

    Vehicle = _vehicle_class()

    road = Road(network=intersection_network(), np_random=np.random.RandomState(0))
    h_auto, h_other = HEADINGS_RAD["intersection"]
    auto = Vehicle(road, [AUTO_LANE_X_M, AUTO_START_Y_M], heading=h_auto, speed=0.0)
    other = Vehicle(road, [CROSS_START_X_M, CROSS_LANE_Y_M], h_other, CROSS_SPEED_KMH * KMH_TO_MS)
    return road, auto, other


def _highway_accel(auto, other, v_max: float, gap_m: float) -> float:
    gap = other.position[0] - auto.position[0] - CAR_LENGTH_M
    return longitudinal_accel(auto.speed, v_max, SIM_DT_S, gap, gap_m, other.speed)


class _IntersectionDriver:
    """Approach, wait at the gap, go once the crossing car is clear; remembers that it went."""

    def __init__(self, v_max: float, gap_m: float) -> None:
        self.v_max, self.gap_m, self.going = v_max, gap_m, False

    def __call__(self, auto, other) -> float:
        auto_right = auto.position[0] + CAR_WIDTH_M / 2
        other_rear = other.position[0] - CAR_LENGTH_M / 2
        if not self.going and other_rear - auto_right >= self.gap_m + GO_CLEARANCE_M:
            self.going = True
        if self.going:
            return longitudinal_accel(auto.speed, self.v_max, SIM_DT_S)
        front = auto.position[1] + CAR_LENGTH_M / 2
        return longitudinal_accel(
            auto.speed,
            min(self.v_max, APPROACH_SPEED_KMH * KMH_TO_MS),
            SIM_DT_S,
            gap_m=CROSS_NEAR_SIDE_Y_M - front,
            target_gap_m=self.gap_m,
        )


def generate_trajectory(task: str, speed_kmh: float, gap_ft: float, seed: int = 0) -> DrivingTrajectory:
    """Drive ``task`` with max speed ``speed_kmh`` (km/h) and min gap ``gap_ft`` (ft).

    Returns ``N_STEPS`` states every ``DT_S`` seconds. The scenario is fully scripted: ``seed``
    changes nothing (it is kept on the result so callers can record it). Raises ``ValueError`` for
    an unknown task or a style outside 40-100 km/h x 10-30 ft, and ``RuntimeError`` if the cars
    ever collide (a bug, never expected).
    """
    check_task(task)
    speed_kmh, gap_ft = check_style(speed_kmh, gap_ft)
    v_max, gap_m = speed_kmh * KMH_TO_MS, gap_ft * FT_TO_M
    if task == "highway":
        road, auto, other = _highway_road()

        def drive(a, o):
            return _highway_accel(a, o, v_max, gap_m)

    else:
        road, auto, other = _intersection_road()
        drive = _IntersectionDriver(v_max, gap_m)
    road.vehicles = [auto, other]
    states = np.empty((N_STEPS, 4))
    for k in range(N_STEPS):
        states[k, 0:2] = auto.position
        states[k, 2:4] = other.position
        if k == N_STEPS - 1:
            break
        for _ in range(SUBSTEPS):
            auto.action = {"steering": 0.0, "acceleration": drive(auto, other)}
            road.step(SIM_DT_S)
            if auto.crashed or other.crashed:
                raise RuntimeError(
                    f"collision in {task} at {speed_kmh:g} km/h, {gap_ft:g} ft (step {k}); "
                    "the styled driver must never collide"
                )
    return DrivingTrajectory(states, DT_S, task, speed_kmh, gap_ft, int(seed))
