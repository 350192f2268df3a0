"""Wind models. The wind acts on the vehicle through its drag (sim.dynamics).

`Wind` is a Protocol: `velocity_ned(t_s, pos_ned) -> (3,)` m/s, the air velocity in the NED
ground frame (the direction the air moves *to*). `describe()` gives a small JSON-able dict for
reports. The simulator samples the wind at `sample_rate_hz` along each integration chunk
(`sample_wind`), using a vectorised `velocity_ned_many(t_s (k,), pos_ned (3,)) -> (k, 3)` where
a model has one.

* `NoWind`
* `ConstantWind(speed_m_s, from_deg)`: meteorological convention, `from_deg` is where the wind
  blows from (0 = from the north, 90 = from the east).
* `DrydenGusts(mean, sigma_m_s, length_m, airspeed_m_s, seed)`: the mean wind plus turbulence
  whose spectra are the Dryden forms (longitudinal: sigma^2 2L/pi / (1 + (L W)^2); lateral and
  vertical: sigma^2 L/pi (1 + 3 (L W)^2) / (1 + (L W)^2)^2, W the spatial frequency in rad/m),
  turned into time at the given airspeed (Taylor's frozen-turbulence hypothesis) and synthesised
  as a sum of sinusoids at log-spaced frequencies with seeded random phases. It is a pure function
  of time (uniform over the vehicle's few metres), so any chunking of a run gives the same gusts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
from numba import njit

from sim.errors import SimulationError
from sim.state import FloatArray


@runtime_checkable
class Wind(Protocol):
    def velocity_ned(self, t_s: float, pos_ned: FloatArray) -> FloatArray: ...

    def describe(self) -> dict[str, object]: ...


def _from_to_ned(speed_m_s: float, from_deg: float) -> FloatArray:
    to_rad = math.radians(from_deg + 180.0)
    return np.array([speed_m_s * math.cos(to_rad), speed_m_s * math.sin(to_rad), 0.0])


@dataclass(frozen=True, slots=True, kw_only=True)
class NoWind:
    def velocity_ned(self, t_s: float, pos_ned: FloatArray) -> FloatArray:
        del t_s, pos_ned
        return np.zeros(3)

    def velocity_ned_many(self, t_s: FloatArray, pos_ned: FloatArray) -> FloatArray:
        del pos_ned
        return np.zeros((len(t_s), 3))

    def describe(self) -> dict[str, object]:
        return {"model": "none", "speed_m_s": 0.0}


#: the strongest mean wind the models accept (a hurricane is 33 m/s; crop spraying stops near 5)
MAX_WIND_M_S = 40.0


@dataclass(frozen=True, slots=True, kw_only=True)
class ConstantWind:
    """A steady horizontal wind of `speed_m_s` blowing from `from_deg` (true bearing)."""

    speed_m_s: float
    from_deg: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_m_s) and 0.0 <= self.speed_m_s <= MAX_WIND_M_S):
            raise SimulationError(
                f"wind speed must be within 0..{MAX_WIND_M_S:g} m/s, got {self.speed_m_s}"
            )
        if not math.isfinite(self.from_deg):
            raise SimulationError("wind direction must be a finite number of degrees")

    def velocity_ned(self, t_s: float, pos_ned: FloatArray) -> FloatArray:
        del t_s, pos_ned
        return _from_to_ned(self.speed_m_s, self.from_deg)

    def velocity_ned_many(self, t_s: FloatArray, pos_ned: FloatArray) -> FloatArray:
        del pos_ned
        return np.tile(_from_to_ned(self.speed_m_s, self.from_deg), (len(t_s), 1))

    def describe(self) -> dict[str, object]:
        return {"model": "constant", "speed_m_s": self.speed_m_s, "from_deg": self.from_deg}


def _dryden_long(omega: FloatArray, sigma: float, length: float) -> FloatArray:
    return sigma**2 * 2.0 * length / math.pi / (1.0 + (length * omega) ** 2)


def _dryden_lat(omega: FloatArray, sigma: float, length: float) -> FloatArray:
    lw2 = (length * omega) ** 2
    return sigma**2 * length / math.pi * (1.0 + 3.0 * lw2) / (1.0 + lw2) ** 2


@dataclass(frozen=True, slots=True, kw_only=True)
class DrydenGusts:
    """Mean wind plus seeded Dryden-type turbulence (see the module docstring).

    sigma_m_s: turbulence intensity (horizontal; vertical uses `vertical_ratio` of it);
    length_m: turbulence scale length (low altitude: a few tens of metres);
    airspeed_m_s: the speed that maps spatial frequencies to time (the mission speed).
    """

    mean: ConstantWind = field(default_factory=lambda: ConstantWind(speed_m_s=0.0))
    sigma_m_s: float = 1.0
    length_m: float = 30.0
    airspeed_m_s: float = 5.0
    vertical_ratio: float = 0.5
    seed: int = 0
    n_modes: int = 64
    _freq: FloatArray = field(init=False, repr=False, compare=False)
    _amp: FloatArray = field(init=False, repr=False, compare=False)
    _phase: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("sigma_m_s", "vertical_ratio"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise SimulationError(f"gust {name} must be >= 0")
        if not (self.length_m > 0.0 and self.airspeed_m_s > 0.0 and self.n_modes >= 4):
            raise SimulationError("gust length_m, airspeed_m_s must be > 0 and n_modes >= 4")
        rng = np.random.default_rng(self.seed)
        # spatial frequencies spanning 0.01/L .. 100/L (log-spaced), mapped to time
        spatial = np.geomspace(0.01 / self.length_m, 100.0 / self.length_m, self.n_modes)
        edges = np.sqrt(spatial[1:] * spatial[:-1])
        edges = np.concatenate(
            [[spatial[0] ** 2 / edges[0]], edges, [spatial[-1] ** 2 / edges[-1]]]
        )
        d_spatial = np.diff(edges)
        amp = np.empty((3, self.n_modes))
        sig = (self.sigma_m_s, self.sigma_m_s, self.sigma_m_s * self.vertical_ratio)
        amp[0] = np.sqrt(2.0 * _dryden_long(spatial, sig[0], self.length_m) * d_spatial)
        amp[1] = np.sqrt(2.0 * _dryden_lat(spatial, sig[1], self.length_m) * d_spatial)
        amp[2] = np.sqrt(2.0 * _dryden_lat(spatial, sig[2], self.length_m) * d_spatial)
        # the one-sided PSD over W >= 0 integrates to sigma^2 (spectra above are two-sided
        # in W and counted on W >= 0 twice); renormalise the finite sum to sigma exactly
        for axis in range(3):
            total = math.sqrt(float(np.sum(amp[axis] ** 2)) / 2.0)
            if total > 0.0:
                amp[axis] *= sig[axis] / total
        object.__setattr__(self, "_freq", spatial * self.airspeed_m_s)
        object.__setattr__(self, "_amp", amp)
        object.__setattr__(self, "_phase", rng.uniform(0.0, 2.0 * math.pi, (3, self.n_modes)))

    def velocity_ned(self, t_s: float, pos_ned: FloatArray) -> FloatArray:
        out: FloatArray = self.velocity_ned_many(np.array([t_s]), pos_ned)[0]
        return out

    def velocity_ned_many(self, t_s: FloatArray, pos_ned: FloatArray) -> FloatArray:
        """Air velocity (k, 3) at times t_s (k,). The gust axes are along/across the mean
        wind (x, y horizontal) and vertical (down positive)."""
        del pos_ned
        t = np.ascontiguousarray(t_s, dtype=np.float64).reshape(-1)
        steps = np.diff(t)
        uniform = len(t) > 2 and bool(np.all(np.abs(steps - steps[0]) <= 1e-9 * max(
            abs(float(steps[0])), 1e-12)))  # fmt: skip
        gust = _gust_sum(t, self._freq, self._amp, self._phase, uniform)  # (k, 3) wind axes
        heading = math.radians(self.mean.from_deg + 180.0)
        c, s = math.cos(heading), math.sin(heading)
        out = np.empty((len(t), 3))
        out[:, 0] = c * gust[:, 0] - s * gust[:, 1]
        out[:, 1] = s * gust[:, 0] + c * gust[:, 1]
        out[:, 2] = gust[:, 2]
        return out + _from_to_ned(self.mean.speed_m_s, self.mean.from_deg)[None, :]

    def describe(self) -> dict[str, object]:
        return {
            "model": "dryden",
            "speed_m_s": self.mean.speed_m_s,
            "from_deg": self.mean.from_deg,
            "sigma_m_s": self.sigma_m_s,
            "length_m": self.length_m,
            "seed": self.seed,
        }


_RESEED = 64  # uniform samples between exact evaluations of the rotation recurrence


@njit(cache=True, error_model="numpy")
def _gust_sum(
    t: FloatArray, freq: FloatArray, amp: FloatArray, phase: FloatArray, uniform: bool
) -> FloatArray:  # pragma: no cover - compiled
    """sum_m amp[a, m] cos(freq[m] t + phase[a, m]) for each time and axis, (k, 3). On a
    uniform time grid each mode is advanced by a rotation (two multiply-adds a sample) and
    re-evaluated exactly every _RESEED samples, so the error stays near 1e-13 m/s."""
    k = t.shape[0]
    out = np.zeros((k, 3))
    n = freq.shape[0]
    dt = t[1] - t[0] if k > 1 else 0.0
    for a in range(3):
        for m in range(n):
            w = freq[m]
            amp_am = amp[a, m]
            if not uniform:
                for i in range(k):
                    out[i, a] += amp_am * math.cos(w * t[i] + phase[a, m])
                continue
            cd = math.cos(w * dt)
            sd = math.sin(w * dt)
            c = 0.0
            s = 0.0
            for i in range(k):
                if i % _RESEED == 0:
                    arg = w * t[i] + phase[a, m]
                    c = math.cos(arg)
                    s = math.sin(arg)
                else:
                    c, s = c * cd - s * sd, s * cd + c * sd
                out[i, a] += amp_am * c
    return out


def sample_wind(wind: Wind, t_s: npt.ArrayLike, pos_ned: FloatArray) -> FloatArray:
    """Wind (k, 3) at times t_s (k,) at position pos_ned (3,): vectorised where the model can."""
    t = np.asarray(t_s, dtype=np.float64)
    many = getattr(wind, "velocity_ned_many", None)
    if many is not None:
        out = np.asarray(many(t, pos_ned), dtype=np.float64)
    else:
        out = np.array([wind.velocity_ned(float(ti), pos_ned) for ti in t], dtype=np.float64)
    if out.shape != (len(t), 3) or not np.all(np.isfinite(out)):
        raise SimulationError("the wind model returned non-finite or wrongly shaped values")
    return out


#: MIL-F-8785C / MIL-HDBK-1797 low-altitude turbulence intensities: the wind speed at 20 ft
#: (6.1 m) W20 that sets sigma_w = 0.1 W20; light 15 kt, moderate 30 kt, severe 45 kt.
GUST_W20_M_S: dict[str, float] = {
    "light": 15.0 * 0.514444,
    "moderate": 30.0 * 0.514444,
    "severe": 45.0 * 0.514444,
}
_FT = 0.3048


def dryden_low_altitude(
    intensity: str | float,
    *,
    alt_m: float,
    mean: ConstantWind,
    airspeed_m_s: float,
    seed: int,
) -> DrydenGusts:
    """Dryden gusts at `alt_m` above the ground with the low-altitude (below 1000 ft) forms of
    MIL-F-8785C / MIL-HDBK-1797, h in feet:

        sigma_w = 0.1 W20;  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
        L_w = h;            L_u = L_v = h / (0.177 + 0.000823 h)^1.2

    `intensity` is "light", "moderate", "severe" or W20 in m/s. The height is clamped to
    10..1000 ft (the forms' range). DrydenGusts has one scale length: it takes L_u, so the
    vertical component (sigma_w, through `vertical_ratio`) is spread over the horizontal
    scale, a little slower than the standard's L_w = h; the variances are the standard's."""
    if isinstance(intensity, str):
        if intensity not in GUST_W20_M_S:
            raise SimulationError(
                f"gust intensity {intensity!r}: use light, moderate, severe or W20 in m/s"
            )
        w20 = GUST_W20_M_S[intensity]
    else:
        w20 = float(intensity)
    if not (math.isfinite(w20) and 0.0 <= w20 <= MAX_WIND_M_S):
        raise SimulationError(f"gust W20 must be within 0..{MAX_WIND_M_S:g} m/s, got {w20}")
    if not math.isfinite(alt_m):
        raise SimulationError("gust height must be a finite number of metres")
    h_ft = min(max(alt_m / _FT, 10.0), 1000.0)
    sigma_w = 0.1 * w20
    sigma_u = sigma_w / (0.177 + 0.000823 * h_ft) ** 0.4
    length_u_m = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * _FT
    return DrydenGusts(
        mean=mean,
        sigma_m_s=sigma_u,
        length_m=length_u_m,
        airspeed_m_s=max(airspeed_m_s, mean.speed_m_s, 0.5),
        vertical_ratio=sigma_w / sigma_u if sigma_u > 0.0 else 0.0,
        seed=seed,
    )
