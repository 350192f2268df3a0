"""The flight model the SITL autopilot flies, as a Protocol, and a kinematic stand-in.

The SITL (sim/sitl/autopilot.py) only needs what a position-controlled multirotor offers: a
position target with a speed, landing, arming, spraying and a clock. sim/vehicle.py's 6-DoF
`Vehicle` satisfies `FlightModel`; `KinematicModel` is a first-order point mass with
acceleration and climb limits, used where the 6-DoF dynamics are not the point (protocol and
mission-logic tests, fast benchmarks). It is not a substitute for the 6-DoF model in validation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from sim.guidance import corner_speed_m_s

FloatArray = npt.NDArray[np.float64]

__all__ = ["FlightModel", "KinematicModel"]


@runtime_checkable
class FlightModel(Protocol):
    """A position-controlled multirotor with a clock (ENU metres, seconds).

    The state is read-only here (properties): the autopilot only reads it and changes it
    through the methods, so a model may expose it as plain attributes or as properties.
    """

    @property
    def t_s(self) -> float: ...
    @property
    def pos_enu(self) -> FloatArray: ...  # (3,)
    @property
    def vel_enu(self) -> FloatArray: ...  # (3,)
    # (3,) roll, pitch, yaw (yaw from north, clockwise: NED heading)
    @property
    def euler_rad(self) -> FloatArray: ...
    @property
    def armed(self) -> bool: ...
    @property
    def landed(self) -> bool: ...
    @property
    def energy_used_wh(self) -> float: ...
    @property
    def battery_pct(self) -> float: ...
    @property
    def tank_l(self) -> float: ...
    @property
    def spraying(self) -> bool: ...

    def arm(self) -> None: ...
    def disarm(self) -> None: ...
    def set_position_target(
        self,
        pos_enu: FloatArray,
        *,
        speed_m_s: float,
        yaw_deg: float | None = None,
        next_enu: FloatArray | None = None,
        radius_m: float = ...,
    ) -> None: ...
    @property
    def target_passed(self) -> bool: ...  # a target given with next_enu is turned
    def land(self) -> None: ...
    def set_spray(self, on: bool, *, rate_l_s: float = ...) -> None: ...
    def advance(self, duration_s: float) -> None: ...


class KinematicModel:
    """A point mass that flies at `speed_m_s` towards its target with limited acceleration.

    `ground_m(x, y)` gives the ground height (ENU up) under a point; the model stands on it when
    landed. Energy: constant hover power plus a term in speed; the tank drains at the spray
    rate while spraying and stops spraying when empty.
    """

    def __init__(
        self,
        *,
        start_enu: FloatArray | None = None,
        ground_m: Callable[[float, float], float] | None = None,
        capacity_wh: float = 400.0,
        hover_power_w: float = 700.0,
        tank_l: float = 10.0,
        accel_m_s2: float = 3.0,
        climb_m_s: float = 2.5,
        descent_m_s: float = 1.5,
        dt_s: float = 0.02,
    ) -> None:
        self.t_s = 0.0
        self.pos_enu = np.zeros(3) if start_enu is None else np.asarray(start_enu, float).copy()
        self.vel_enu = np.zeros(3)
        self.euler_rad = np.zeros(3)
        self.armed = False
        self.landed = True
        self.energy_used_wh = 0.0
        self.capacity_wh = capacity_wh
        self.hover_power_w = hover_power_w
        self.tank_l = tank_l
        self.tank_capacity_l = tank_l
        self.spraying = False
        self.rate_l_s = 0.0
        self.accel_m_s2 = accel_m_s2
        self.climb_m_s = climb_m_s
        self.descent_m_s = descent_m_s
        self.dt_s = dt_s
        self._ground = ground_m
        self._target: FloatArray = self.pos_enu.copy()
        self._speed_m_s = 5.0
        self._pass_m_s = 0.0  # speed at the target when it is flown through (a fast waypoint)
        self._through = False  # the target was given with the next one (flown through)
        self._turn_start_m = 0.0  # distance before a flown-through target where the turn starts
        self._landing = False
        self._yaw_rad = 0.0
        self._yaw_turn_rad = 0.0  # left of a commanded turn (turn_yaw), signed
        self._yaw_rate_rad_s = 0.0
        self._yaw_fixed = False  # heading commanded: no longer along the track
        self.pos_enu[2] = max(self.pos_enu[2], self.ground_at(self.pos_enu))

    @property
    def battery_pct(self) -> float:
        return max(0.0, 100.0 * (1.0 - self.energy_used_wh / self.capacity_wh))

    def ground_at(self, pos: FloatArray) -> float:
        if self._ground is None:
            return 0.0
        h = float(self._ground(float(pos[0]), float(pos[1])))
        return h if math.isfinite(h) else 0.0

    def arm(self) -> None:
        self.armed = True
        self._target = self.pos_enu.copy()
        self._landing = False

    def disarm(self) -> None:
        self.armed = False
        self.spraying = False
        self.vel_enu[:] = 0.0

    def set_position_target(
        self,
        pos_enu: FloatArray,
        *,
        speed_m_s: float,
        yaw_deg: float | None = None,
        next_enu: FloatArray | None = None,
        radius_m: float = 0.5,
    ) -> None:
        """Fly to `pos_enu`; with `next_enu` pass it at the corner speed of
        sim.guidance.corner_speed_m_s (a fast waypoint) instead of stopping there."""
        self._target = np.asarray(pos_enu, dtype=float).copy()
        self._speed_m_s = max(float(speed_m_s), 0.1)
        self._pass_m_s = 0.0
        self._turn_start_m = 0.0
        self._through = next_enu is not None
        if next_enu is not None:
            after = np.asarray(next_enu, dtype=float)
            here = self.pos_enu
            u, w = self._target - here, after - self._target
            nu, nw = float(np.linalg.norm(u)), float(np.linalg.norm(w))
            if nu > 1e-6 and nw > 1e-6:
                cos = float(np.clip(np.dot(u, w) / (nu * nw), -1.0, 1.0))
                turn = math.degrees(math.acos(cos))
                # no faster than it can stop on the next leg (which may end in a hold)
                self._pass_m_s = min(
                    corner_speed_m_s(turn, max(radius_m, 0.05), self.accel_m_s2, self._speed_m_s),
                    math.sqrt(self.accel_m_s2 * nw),
                )
                # the turn starts where an arc at the corner speed and the acceleration limit
                # is tangent to both legs, so it cuts inside the corner as ArduCopter's blend
                arc_m = self._pass_m_s**2 / self.accel_m_s2
                self._turn_start_m = min(arc_m * math.tan(math.radians(min(turn, 179.0)) / 2.0),
                                         0.5 * nu, 0.5 * nw)  # fmt: skip
        self._landing = False
        self._yaw_turn_rad = 0.0
        self._yaw_fixed = yaw_deg is not None and math.isfinite(yaw_deg)
        if yaw_deg is not None and math.isfinite(yaw_deg):
            self._yaw_rad = math.radians(yaw_deg)

    @property
    def target_passed(self) -> bool:
        """A target flown through (set_position_target's next_enu) is reached."""
        if not self._through or self._landing:
            return False
        dist = float(np.linalg.norm(self._target - self.pos_enu))
        step_m = 2.0 * float(np.linalg.norm(self.vel_enu)) * self.dt_s
        return dist <= max(0.25, step_m, self._turn_start_m)

    def turn_yaw(self, offset_deg: float, rate_deg_s: float) -> None:
        """Turn the heading by `offset_deg` (positive clockwise) at `rate_deg_s`, then hold it
        (until the next position target without a heading)."""
        self._yaw_turn_rad = math.radians(offset_deg)
        self._yaw_rate_rad_s = math.radians(max(rate_deg_s, 1.0))
        self._yaw_fixed = True

    def land(self) -> None:
        """Descend to the ground below the current horizontal target, then stop."""
        self._landing = True

    def refill_tank(self) -> None:
        self.tank_l = self.tank_capacity_l

    def set_spray(self, on: bool, *, rate_l_s: float = 0.05) -> None:
        self.spraying = bool(on) and self.tank_l > 0.0
        self.rate_l_s = rate_l_s

    def advance(self, duration_s: float) -> None:
        steps = max(1, math.ceil(duration_s / self.dt_s - 1e-9))
        dt = duration_s / steps
        for _ in range(steps):
            self._step(dt)

    def _along_track(self, delta: FloatArray) -> FloatArray:
        """Velocity (ENU) along the straight 3-D line to the target, as ArduCopter's waypoint
        controller flies a leg: its horizontal part within the speed, its vertical part within
        the climb or descent rate, braking in time to stop (or, for a target flown through, to
        enter the turn at the corner speed where the turn starts)."""
        d3 = float(np.linalg.norm(delta))
        if d3 < 1e-6:
            return np.zeros(3)
        d_h, d_z = float(np.hypot(*delta[:2])), float(delta[2])
        brake_m = max(0.0, d3 - self._turn_start_m) if self._through else d3
        v = math.sqrt(self._pass_m_s**2 + 2.0 * self.accel_m_s2 * brake_m)
        if d_h > 1e-6:
            v = min(v, self._speed_m_s * d3 / d_h)
        if abs(d_z) > 1e-6:
            z_max = self.climb_m_s if d_z > 0.0 else self.descent_m_s
            v = min(v, z_max * d3 / abs(d_z))
        return np.asarray(delta / d3 * v, dtype=np.float64)

    def _step(self, dt: float) -> None:
        self.t_s += dt
        if not self.armed:
            return
        ground = self.ground_at(self.pos_enu)
        if self._landing:
            target = np.array([self._target[0], self._target[1], ground - 1.0])
        else:
            target = self._target
        delta = target - self.pos_enu
        want = np.zeros(3)
        if self._landing:
            # straight down at the descent rate, braking into the ground
            dist = float(np.hypot(*delta[:2]))
            if dist > 1e-6:
                v_h = min(self._speed_m_s, math.sqrt(2.0 * self.accel_m_s2 * dist))
                want[:2] = delta[:2] / dist * v_h
            v_z = math.sqrt(2.0 * self.accel_m_s2 * abs(delta[2]))
            want[2] = np.clip(math.copysign(v_z, delta[2]), -self.descent_m_s, self.climb_m_s)
        else:
            want = self._along_track(delta)
        change = want - self.vel_enu
        limit = self.accel_m_s2 * dt
        norm = float(np.linalg.norm(change))
        if norm > limit:
            change *= limit / norm
        self.vel_enu = self.vel_enu + change
        self.pos_enu = self.pos_enu + self.vel_enu * dt
        if self.pos_enu[2] <= ground:
            self.pos_enu[2] = ground
            self.vel_enu[2] = max(self.vel_enu[2], 0.0)
            if self._landing or want[2] <= 0.0:
                self.vel_enu[:] = 0.0
        self.landed = self.pos_enu[2] <= ground + 0.05 and self.vel_enu[2] < 0.1
        speed = float(np.linalg.norm(self.vel_enu))
        power_w = self.hover_power_w * (1.0 + 0.01 * speed * speed) if not self.landed else 30.0
        self.energy_used_wh += power_w * dt / 3600.0
        if self.spraying:
            self.tank_l = max(0.0, self.tank_l - self.rate_l_s * dt)
            if self.tank_l <= 0.0:
                self.spraying = False
        # attitude: tilt with acceleration, yaw along the track (NED heading) unless commanded
        if self._yaw_turn_rad != 0.0:
            turn = math.copysign(min(abs(self._yaw_turn_rad), self._yaw_rate_rad_s * dt),
                                 self._yaw_turn_rad)  # fmt: skip
            self._yaw_rad = (self._yaw_rad + turn) % (2.0 * math.pi)
            self._yaw_turn_rad -= turn
        elif speed > 0.5 and not self._yaw_fixed:
            self._yaw_rad = math.atan2(self.vel_enu[0], self.vel_enu[1])
        acc = change / dt
        forward = acc[0] * math.sin(self._yaw_rad) + acc[1] * math.cos(self._yaw_rad)
        right = acc[0] * math.cos(self._yaw_rad) - acc[1] * math.sin(self._yaw_rad)
        self.euler_rad = np.array(
            [math.atan2(right, 9.81), math.atan2(-forward, 9.81), self._yaw_rad]
        )
