"""The styled driver's longitudinal controller: track a speed and a gap with acceleration limits.

The command is the smaller of two accelerations (both m/s^2):

* speed tracking ``K_SPEED * (v_target - v)``;
* gap tracking (when an obstacle is ahead): the closing speed to the obstacle follows a braking curve
  ``c_des(e) = sqrt(2 * COMFORT_BRAKE * e)`` of the gap error ``e = gap - target_gap`` (m), switching
  to ``GAP_GAIN * e`` near the target so the approach ends without overshoot; a feed-forward term
  (the curve's own slope) plus ``K_TRACK`` times the speed error follows that curve.

The result is clipped to ``[-MAX_BRAKE, MAX_ACCEL]`` and never makes the speed negative.
"""

from __future__ import annotations

import math

MAX_ACCEL = 3.5  # m/s^2, acceleration limit
COMFORT_BRAKE = 3.5  # m/s^2, deceleration the braking curve plans with
MAX_BRAKE = 6.0  # m/s^2, hard deceleration limit
K_SPEED = 3.0  # 1/s, speed-tracking gain
GAP_GAIN = 2.0  # 1/s, closing-speed gain near the target gap
K_TRACK = 5.0  # 1/s, gain on the error to the braking curve

_E_LINEAR = 2.0 * COMFORT_BRAKE / GAP_GAIN**2  # m, where sqrt and linear curves meet


def _closing_curve(gap_error_m: float) -> tuple[float, float]:
    """Desired closing speed (m/s) for a gap error (m) and its slope d c_des / d e (1/s)."""
    if gap_error_m > _E_LINEAR:
        c = math.sqrt(2.0 * COMFORT_BRAKE * gap_error_m)
        return c, COMFORT_BRAKE / c
    return GAP_GAIN * gap_error_m, GAP_GAIN


def longitudinal_accel(
    speed: float,
    target_speed: float,
    dt: float,
    gap_m: float | None = None,
    target_gap_m: float = 0.0,
    obstacle_speed: float = 0.0,
) -> float:
    """Acceleration (m/s^2) for one control step of ``dt`` seconds.

    ``speed``, ``target_speed`` and ``obstacle_speed`` are m/s along the car's direction;
    ``gap_m`` is the bumper-to-bumper distance (m) to the obstacle ahead (``None``: empty road), which
    the controller approaches down to ``target_gap_m`` and then holds while matching its speed.
    """
    accel = K_SPEED * (target_speed - speed)
    if gap_m is not None:
        closing = speed - obstacle_speed
        c_des, slope = _closing_curve(gap_m - target_gap_m)
        # d/dt c_des = slope * d e/dt = -slope * closing (the obstacle drives at constant speed)
        accel = min(accel, -slope * closing + K_TRACK * (obstacle_speed + c_des - speed))
    accel = min(MAX_ACCEL, max(-MAX_BRAKE, accel))
    return max(accel, -speed / dt)  # never reverse
