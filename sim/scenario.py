"""A Monte-Carlo scenario: the spread of the conditions a mission may be flown in, and one draw.

`Scenario` describes distributions (wind speed and direction from a forecast, Dryden gust
intensity, navigation-sensor errors, dry-mass and battery-capacity spread); `draw(seed)` gives
the `RunParams` of one flight. The same seed gives the same RunParams on any machine: the only
randomness is a numpy Generator (PCG64) seeded from `SeedSequence([seed, STREAM])`, no global
state. The draws are made in this order, always all of them (a quantity with no spread still
consumes its draw, so adding a spread to one never changes the others):

1. wind speed (m/s), clipped to 0..MAX_WIND_M_S
2. wind direction, the bearing it blows from (deg), wrapped to 0..360
3. dry mass (kg)
4. battery capacity (Wh)
5. the gust seed (an integer: the Dryden phases, sim.wind.DrydenGusts)
6. the navigation-error seed (an integer: the Gauss-Markov error process below)

Distributions (`Dist`): "fixed" (the mean), "uniform" (mean +- spread, spread the half-width),
"normal" (spread the standard deviation, truncated at 3 sigma so no draw is absurd).

Navigation error: the autopilot steers its *estimate* of the position onto the plan, so a
navigation error e(t) moves the true track by -e(t). It is modelled as a first-order
Gauss-Markov process per axis (stationary, standard deviation sigma, correlation time tau):
GNSS horizontal (east, north) and, for the height, the barometer (ArduPilot's EKF3 default
height source, EK3_SRC1_POSZ = 1) or the GNSS vertical (`height_source = "gnss"`).
`RunParams.nav_error_enu(times_s)` samples it at given times. White measurement noise is not
modelled: the EKF filters it far below these slow errors.

`Scenario.from_json(text)` reads the JSON form (keys as the field names; a Dist as
{"kind": ..., "mean": ..., "spread": ...}, or a number for a fixed value).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.errors import SimulationError
from sim.params import AIRFRAMES, Airframe
from sim.state import GRAVITY_M_S2, FloatArray
from sim.wind import (
    GUST_W20_M_S,
    MAX_WIND_M_S,
    ConstantWind,
    NoWind,
    Wind,
    dryden_low_altitude,
)

__all__ = ["STREAM", "Dist", "RunParams", "Scenario", "ScenarioError"]

#: the second word of every run's SeedSequence: keeps scenario draws apart from other streams
STREAM = 0x5C3E
_KINDS = ("fixed", "uniform", "normal")
_GUSTS = ("none", *GUST_W20_M_S)


class ScenarioError(SimulationError):
    """A scenario that cannot be used (a malformed file, an impossible spread)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Dist:
    """A scalar distribution: fixed, uniform (mean +- spread) or normal (sd = spread, +-3 sd)."""

    kind: str = "fixed"
    mean: float = 0.0
    spread: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ScenarioError(f"distribution kind {self.kind!r}: use one of {', '.join(_KINDS)}")
        for name in ("mean", "spread"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ScenarioError(f"distribution {name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ScenarioError(f"distribution {name} must be finite, got {value}")
            object.__setattr__(self, name, float(value))
        if self.spread < 0.0:
            raise ScenarioError(f"distribution spread must be >= 0, got {self.spread}")

    def sample(self, rng: np.random.Generator) -> float:
        """One value; consumes exactly one uniform draw whatever the kind."""
        u = float(rng.random())
        if self.kind == "uniform":
            return self.mean + self.spread * (2.0 * u - 1.0)
        if self.kind == "normal":
            from scipy.special import ndtri

            p = 0.00135 + (1.0 - 2.0 * 0.00135) * u  # the inverse CDF truncated at 3 sigma
            return self.mean + self.spread * float(ndtri(p))
        return self.mean

    @property
    def low(self) -> float:
        return self.mean - (self.spread if self.kind == "uniform" else 3.0 * self.spread)

    @property
    def high(self) -> float:
        return self.mean + (self.spread if self.kind == "uniform" else 3.0 * self.spread)

    @classmethod
    def parse(cls, value: Any, what: str) -> Dist:
        if isinstance(value, Dist):
            return value
        if isinstance(value, int | float) and not isinstance(value, bool):
            return cls(kind="fixed", mean=float(value))
        if isinstance(value, Mapping):
            unknown = set(value) - {"kind", "mean", "spread"}
            if unknown:
                raise ScenarioError(f"{what}: unknown keys {sorted(unknown)}")
            try:
                return cls(**dict(value))
            except TypeError as exc:
                raise ScenarioError(f"{what}: {exc}") from None
            except ScenarioError as exc:
                raise ScenarioError(f"{what}: {exc}") from None
        raise ScenarioError(f"{what} must be a number or {{kind, mean, spread}}, got {value!r}")

    def to_json(self) -> dict[str, object]:
        return {"kind": self.kind, "mean": self.mean, "spread": self.spread}


@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    """The conditions of a Monte-Carlo validation (see the module docstring).

    wind_speed_m_s, wind_from_deg: the forecast; gusts: "none" or a MIL-F-8785C intensity
    ("light", "moderate", "severe"), gust_alt_m the height they are evaluated at;
    gnss_h_m, gnss_v_m, baro_m: standard deviations of the navigation errors (m), with their
    correlation times; dry_mass_kg, battery_wh: None for the airframe's own value."""

    airframe: str = "sprayer"
    wind_speed_m_s: Dist = Dist()
    wind_from_deg: Dist = Dist(mean=270.0)
    gusts: str = "none"
    gust_alt_m: float = 4.0
    gnss_h_m: float = 0.0
    gnss_v_m: float = 0.0
    baro_m: float = 0.0
    height_source: str = "baro"
    gnss_tau_s: float = 60.0
    baro_tau_s: float = 120.0
    dry_mass_kg: Dist | None = None
    battery_wh: Dist | None = None

    def __post_init__(self) -> None:
        if self.airframe not in AIRFRAMES:
            raise ScenarioError(
                f"airframe {self.airframe!r}: use one of {', '.join(sorted(AIRFRAMES))}"
            )
        if self.gusts not in _GUSTS:
            raise ScenarioError(f"gusts {self.gusts!r}: use one of {', '.join(_GUSTS)}")
        if self.height_source not in ("baro", "gnss"):
            raise ScenarioError("height_source must be 'baro' or 'gnss'")
        for name in ("gust_alt_m", "gnss_h_m", "gnss_v_m", "baro_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise ScenarioError(f"{name} must be a number >= 0, got {value!r}")
        for name in ("gnss_tau_s", "baro_tau_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ScenarioError(f"{name} must be a number > 0, got {value!r}")
        if self.wind_speed_m_s.low < 0.0 and self.wind_speed_m_s.kind == "uniform":
            raise ScenarioError("the wind speed range goes below 0 m/s")
        if self.wind_speed_m_s.mean > MAX_WIND_M_S:
            raise ScenarioError(f"the mean wind speed exceeds {MAX_WIND_M_S:g} m/s")
        base = AIRFRAMES[self.airframe]
        for name, dist in (("dry_mass_kg", self.dry_mass_kg), ("battery_wh", self.battery_wh)):
            if dist is not None and dist.low <= 0.0:
                raise ScenarioError(f"{name} spread reaches {dist.low:g}: it must stay > 0")
        if self.dry_mass_kg is not None:
            top = self.dry_mass_kg.high + base.liquid_kg_l * base.tank_capacity_l
            if base.max_thrust_n() < 1.2 * top * GRAVITY_M_S2:
                raise ScenarioError(
                    f"dry mass up to {self.dry_mass_kg.high:.1f} kg: {base.name} could not climb"
                )

    # --- reading and writing
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> Scenario:
        if not isinstance(data, Mapping):
            raise ScenarioError("a scenario must be a JSON object")
        fields = {f.name for f in dataclasses.fields(cls)}
        known = fields | {"limits", "comment"}  # limits are the ground station's, read there
        unknown = set(data) - known
        if unknown:
            raise ScenarioError(f"unknown scenario keys {sorted(unknown)}")
        kwargs: dict[str, Any] = {}
        for name in fields & set(data):
            value = data[name]
            if name in ("wind_speed_m_s", "wind_from_deg"):
                kwargs[name] = Dist.parse(value, name)
            elif name in ("dry_mass_kg", "battery_wh"):
                kwargs[name] = None if value is None else Dist.parse(value, name)
            elif name in ("airframe", "gusts", "height_source"):
                if not isinstance(value, str):
                    raise ScenarioError(f"{name} must be a string, got {value!r}")
                kwargs[name] = value
            else:
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ScenarioError(f"{name} must be a number, got {value!r}")
                kwargs[name] = float(value)
        return cls(**kwargs)

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(f"the scenario is not valid JSON: {exc}") from None
        return cls.from_mapping(data)

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = value.to_json() if isinstance(value, Dist) else value
        return out

    # --- one run
    def draw(self, seed: int) -> RunParams:
        """The RunParams of run `seed` (order of the draws in the module docstring)."""
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ScenarioError(f"a run seed must be an integer >= 0, got {seed!r}")
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), STREAM])))
        base = AIRFRAMES[self.airframe]
        speed = min(max(self.wind_speed_m_s.sample(rng), 0.0), MAX_WIND_M_S)
        from_deg = self.wind_from_deg.sample(rng) % 360.0
        mass = (self.dry_mass_kg or Dist(mean=base.dry_mass_kg)).sample(rng)
        battery = (self.battery_wh or Dist(mean=base.battery_wh)).sample(rng)
        gust_seed = int(rng.integers(0, 2**31 - 1))
        nav_seed = int(rng.integers(0, 2**31 - 1))
        vertical = self.baro_m if self.height_source == "baro" else self.gnss_v_m
        v_tau = self.baro_tau_s if self.height_source == "baro" else self.gnss_tau_s
        return RunParams(
            seed=int(seed),
            airframe=self.airframe,
            wind_speed_m_s=speed,
            wind_from_deg=from_deg,
            gusts=self.gusts,
            gust_alt_m=self.gust_alt_m,
            gust_seed=gust_seed,
            dry_mass_kg=mass,
            battery_wh=battery,
            nav_sigma_m=(self.gnss_h_m, self.gnss_h_m, vertical),
            nav_tau_s=(self.gnss_tau_s, self.gnss_tau_s, v_tau),
            nav_seed=nav_seed,
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class RunParams:
    """Everything that makes run `seed` differ from another (JSON-able through `to_json`)."""

    seed: int
    airframe: str
    wind_speed_m_s: float
    wind_from_deg: float
    gusts: str
    gust_alt_m: float
    gust_seed: int
    dry_mass_kg: float
    battery_wh: float
    nav_sigma_m: tuple[float, float, float]  # east, north, up
    nav_tau_s: tuple[float, float, float]
    nav_seed: int

    def wind(self, airspeed_m_s: float = 5.0) -> Wind:
        """The run's wind: the mean wind plus its Dryden gusts (or calm)."""
        if self.wind_speed_m_s <= 0.0 and self.gusts == "none":
            return NoWind()
        mean = ConstantWind(speed_m_s=self.wind_speed_m_s, from_deg=self.wind_from_deg)
        if self.gusts == "none":
            return mean
        return dryden_low_altitude(
            self.gusts, alt_m=self.gust_alt_m, mean=mean, airspeed_m_s=airspeed_m_s,
            seed=self.gust_seed,
        )  # fmt: skip

    def airframe_params(self) -> Airframe:
        """The airframe with the run's dry mass (inertia scaled with it) and battery."""
        base = AIRFRAMES[self.airframe]
        scale = self.dry_mass_kg / base.dry_mass_kg
        jx, jy, jz = base.inertia_dry_kg_m2
        return dataclasses.replace(
            base, dry_mass_kg=self.dry_mass_kg, battery_wh=self.battery_wh,
            inertia_dry_kg_m2=(jx * scale, jy * scale, jz * scale),
        )  # fmt: skip

    @property
    def has_nav_error(self) -> bool:
        return any(s > 0.0 for s in self.nav_sigma_m)

    def nav_error_enu(self, times_s: FloatArray) -> FloatArray:
        """The navigation error (k, 3) ENU at increasing times (k,): a stationary first-order
        Gauss-Markov process per axis, the same for the same seed and times."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        if len(t) and np.any(np.diff(t) < 0.0):
            raise ScenarioError("navigation-error times must be increasing")
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([self.nav_seed, 1])))
        normal = rng.standard_normal((len(t), 3))
        out = np.zeros((len(t), 3))
        sigma = np.asarray(self.nav_sigma_m)
        tau = np.asarray(self.nav_tau_s)
        for k in range(len(t)):
            if k == 0:
                out[0] = sigma * normal[0]
                continue
            a = np.exp(-(t[k] - t[k - 1]) / tau)
            out[k] = a * out[k - 1] + sigma * np.sqrt(1.0 - a * a) * normal[k]
        return out

    def to_json(self) -> dict[str, object]:
        return {
            "seed": self.seed,
            "wind_speed_m_s": round(self.wind_speed_m_s, 4),
            "wind_from_deg": round(self.wind_from_deg, 3),
            "gusts": self.gusts,
            "gust_seed": self.gust_seed,
            "dry_mass_kg": round(self.dry_mass_kg, 4),
            "battery_wh": round(self.battery_wh, 3),
            "nav_sigma_m": list(self.nav_sigma_m),
            "nav_seed": self.nav_seed,
        }
