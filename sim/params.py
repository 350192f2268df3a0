"""Airframes as parameter data with units.

Two quadrotors in the paper's "+" layout (rotor 1 front, 2 right, 3 back, 4 left):

* `Q4T` — a MAVTech Q4T-like 5 kg survey quad (the paper's simulated vehicle).
* `SPRAYER_25KG` — a crop sprayer at the EU Specific-category limit: 15 kg dry (frame,
  batteries, pump) plus a 10 L tank, 25 kg MTOW. Its mass and inertia fall as the tank empties.

The numbers are plausible values for machines of that class, not a manufacturer's data sheet:
rotor constants are chosen so that the vehicle hovers at about 60 % of its maximum rotor speed
(thrust-to-weight about 2.2 at MTOW), inertias follow from arm length and mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.errors import SimulationError
from sim.state import (
    GRAVITY_M_S2,
    N_PARAMS,
    P_ARM,
    P_G,
    P_JR,
    P_JXX,
    P_JYY,
    P_JZZ,
    P_KDX,
    P_KDY,
    P_KDZ,
    P_KQ,
    P_KT,
    P_MASS,
    P_WMAX,
    P_WMIN,
    FloatArray,
)


@dataclass(frozen=True, slots=True, kw_only=True)
class Airframe:
    """A quadrotor's physical parameters. Every field carries its unit in its name.

    The liquid in the tank sits at the centre of mass; it adds `tank_l * liquid_kg_l` to the mass
    and that mass times `tank_gyration_m**2` to each moment of inertia.
    """

    name: str
    dry_mass_kg: float  # everything but the liquid: frame, motors, battery, pump, payload
    inertia_dry_kg_m2: tuple[float, float, float]  # Jxx, Jyy, Jzz without liquid
    arm_m: float  # centre to rotor axis (l in eqs 2-3)
    k_thrust_n_s2: float  # K_T: T = K_T w^2, N/(rad/s)^2
    k_torque_n_m_s2: float  # K_q: tau = (-1)^(i+1) K_q w^2, N m/(rad/s)^2
    rotor_inertia_kg_m2: float  # J_r of one rotor (propeller + motor bell)
    rotor_radius_m: float
    rotor_min_rad_s: float  # idle speed while armed
    rotor_max_rad_s: float
    drag_n_s_m: tuple[float, float, float]  # linear drag k_dx, k_dy, k_dz (N per m/s of airspeed)
    max_tilt_deg: float = 25.0
    tank_capacity_l: float = 0.0
    liquid_kg_l: float = 1.0
    tank_gyration_m: float = 0.15
    pump_l_s: float = 0.0  # nominal spray rate
    pump_power_w: float = 0.0
    battery_wh: float = 200.0
    battery_reserve_pct: float = 20.0
    figure_of_merit: float = 0.65  # rotor: ideal induced power / shaft power
    drive_efficiency: float = 0.85  # motor + ESC: shaft power / electrical power
    avionics_power_w: float = 15.0
    air_density_kg_m3: float = 1.225

    def __post_init__(self) -> None:
        positive = (
            "dry_mass_kg",
            "arm_m",
            "k_thrust_n_s2",
            "k_torque_n_m_s2",
            "rotor_inertia_kg_m2",
            "rotor_radius_m",
            "rotor_max_rad_s",
            "battery_wh",
            "air_density_kg_m3",
        )
        for field in positive:
            value = getattr(self, field)
            if not (math.isfinite(value) and value > 0.0):
                raise SimulationError(f"airframe {self.name!r}: {field} must be > 0, got {value}")
        if any(not (j > 0.0) for j in self.inertia_dry_kg_m2):
            raise SimulationError(f"airframe {self.name!r}: inertias must be > 0")
        if any(not (k >= 0.0) for k in self.drag_n_s_m):
            raise SimulationError(f"airframe {self.name!r}: drag coefficients must be >= 0")
        if not 0.0 <= self.rotor_min_rad_s < self.rotor_max_rad_s:
            raise SimulationError(
                f"airframe {self.name!r}: need 0 <= rotor_min_rad_s < rotor_max_rad_s"
            )
        if not 0.0 < self.max_tilt_deg < 60.0:
            raise SimulationError(f"airframe {self.name!r}: max_tilt_deg must be in (0, 60)")
        if not (0.0 < self.figure_of_merit <= 1.0 and 0.0 < self.drive_efficiency <= 1.0):
            raise SimulationError(f"airframe {self.name!r}: efficiencies must be in (0, 1]")
        if not 0.0 <= self.battery_reserve_pct < 100.0:
            raise SimulationError(f"airframe {self.name!r}: battery reserve must be in [0, 100)")
        if self.tank_capacity_l < 0.0 or self.pump_l_s < 0.0:
            raise SimulationError(f"airframe {self.name!r}: tank and pump must be >= 0")
        if self.max_thrust_n(self.tank_capacity_l) < 1.2 * self.weight_n(self.tank_capacity_l):
            raise SimulationError(
                f"airframe {self.name!r}: full-tank weight exceeds 1/1.2 of the maximum thrust; "
                "it could not climb"
            )

    # --- mass properties -------------------------------------------------------------------
    def mass_kg(self, tank_l: float) -> float:
        """Total mass with `tank_l` litres of liquid on board."""
        return self.dry_mass_kg + self.liquid_kg_l * max(tank_l, 0.0)

    def inertia_kg_m2(self, tank_l: float) -> tuple[float, float, float]:
        """(Jxx, Jyy, Jzz) with `tank_l` litres on board."""
        extra = self.liquid_kg_l * max(tank_l, 0.0) * self.tank_gyration_m**2
        jx, jy, jz = self.inertia_dry_kg_m2
        return (jx + extra, jy + extra, jz + extra)

    def weight_n(self, tank_l: float) -> float:
        return self.mass_kg(tank_l) * GRAVITY_M_S2

    # --- rotor limits ----------------------------------------------------------------------
    def max_thrust_n(self, tank_l: float = 0.0) -> float:
        """u1_max = 4 K_T w_max^2 (independent of the load; the argument is for symmetry)."""
        del tank_l
        return 4.0 * self.k_thrust_n_s2 * self.rotor_max_rad_s**2

    def hover_rotor_rad_s(self, tank_l: float) -> float:
        """w_hover = sqrt(m g / (4 K_T))."""
        return math.sqrt(self.weight_n(tank_l) / (4.0 * self.k_thrust_n_s2))

    @property
    def disk_area_m2(self) -> float:
        return math.pi * self.rotor_radius_m**2

    @property
    def usable_energy_wh(self) -> float:
        """Battery energy above the reserve."""
        return self.battery_wh * (1.0 - self.battery_reserve_pct / 100.0)


def dynamics_params(airframe: Airframe, tank_l: float) -> FloatArray:
    """The packed parameter vector (N_PARAMS,) the compiled dynamics read (see sim.state)."""
    params = np.zeros(N_PARAMS)
    jx, jy, jz = airframe.inertia_kg_m2(tank_l)
    params[P_MASS] = airframe.mass_kg(tank_l)
    params[P_JXX] = jx
    params[P_JYY] = jy
    params[P_JZZ] = jz
    params[P_JR] = airframe.rotor_inertia_kg_m2
    params[P_KT] = airframe.k_thrust_n_s2
    params[P_KQ] = airframe.k_torque_n_m_s2
    params[P_ARM] = airframe.arm_m
    params[P_KDX], params[P_KDY], params[P_KDZ] = airframe.drag_n_s_m
    params[P_G] = GRAVITY_M_S2
    params[P_WMIN] = airframe.rotor_min_rad_s
    params[P_WMAX] = airframe.rotor_max_rad_s
    return params


# A MAVTech Q4T-like quad: 5 kg MTOW, 15" propellers, 6S 10 Ah battery.
Q4T = Airframe(
    name="Q4T-like 5 kg quad",
    dry_mass_kg=5.0,
    inertia_dry_kg_m2=(0.08, 0.08, 0.14),
    arm_m=0.35,
    k_thrust_n_s2=4.5e-5,  # hover at ~522 rad/s (5000 rpm)
    k_torque_n_m_s2=9.0e-7,
    rotor_inertia_kg_m2=1.0e-4,
    rotor_radius_m=0.19,
    rotor_min_rad_s=80.0,
    rotor_max_rad_s=780.0,
    drag_n_s_m=(0.35, 0.35, 0.5),
    battery_wh=222.0,
    battery_reserve_pct=20.0,
    avionics_power_w=15.0,
)

# A 25 kg MTOW crop sprayer: 15 kg dry with batteries, 10 L tank, 30" propellers.
SPRAYER_25KG = Airframe(
    name="25 kg sprayer (10 L tank)",
    dry_mass_kg=15.0,
    inertia_dry_kg_m2=(1.3, 1.3, 2.4),
    arm_m=0.75,
    k_thrust_n_s2=5.0e-4,  # hover at ~350 rad/s full, ~271 rad/s empty
    k_torque_n_m_s2=1.5e-5,
    rotor_inertia_kg_m2=2.0e-3,
    rotor_radius_m=0.38,
    rotor_min_rad_s=60.0,
    rotor_max_rad_s=520.0,
    drag_n_s_m=(1.2, 1.2, 1.6),
    tank_capacity_l=10.0,
    tank_gyration_m=0.15,
    pump_l_s=0.05,
    pump_power_w=40.0,
    battery_wh=1300.0,
    battery_reserve_pct=25.0,
    avionics_power_w=30.0,
)

AIRFRAMES: dict[str, Airframe] = {"q4t": Q4T, "sprayer": SPRAYER_25KG}
