"""Wind models: direction convention, seeded gusts with the asked intensity, vehicle response."""

from __future__ import annotations

import numpy as np
import pytest

from sim.errors import SimulationError
from sim.params import Q4T
from sim.vehicle import Vehicle
from sim.wind import ConstantWind, DrydenGusts, NoWind, Wind, sample_wind


def test_constant_wind_blows_from_its_bearing() -> None:
    north = ConstantWind(speed_m_s=5.0, from_deg=0.0).velocity_ned(0.0, np.zeros(3))
    np.testing.assert_allclose(north, [-5.0, 0.0, 0.0], atol=1e-12)  # from the north: to the south
    west = ConstantWind(speed_m_s=3.0, from_deg=270.0).velocity_ned(7.0, np.ones(3))
    np.testing.assert_allclose(west, [0.0, 3.0, 0.0], atol=1e-12)
    assert isinstance(NoWind(), Wind) and isinstance(ConstantWind(speed_m_s=1.0), Wind)
    with pytest.raises(SimulationError):
        ConstantWind(speed_m_s=-1.0)


def test_dryden_gusts_are_seeded_with_the_requested_statistics() -> None:
    mean = ConstantWind(speed_m_s=5.0, from_deg=90.0)
    gusts = DrydenGusts(mean=mean, sigma_m_s=1.5, length_m=30.0, airspeed_m_s=5.0, seed=7)
    t = np.arange(0.0, 3000.0, 0.05)
    w = sample_wind(gusts, t, np.zeros(3))
    again = sample_wind(
        DrydenGusts(mean=mean, sigma_m_s=1.5, length_m=30.0, seed=7), t, np.zeros(3)
    )
    other = sample_wind(
        DrydenGusts(mean=mean, sigma_m_s=1.5, length_m=30.0, seed=8), t, np.zeros(3)
    )
    np.testing.assert_array_equal(w, again)
    assert np.abs(w - other).max() > 0.5
    np.testing.assert_allclose(w.mean(axis=0), [0.0, -5.0, 0.0], atol=0.4)
    np.testing.assert_allclose(w.std(axis=0), [1.5, 1.5, 0.75], rtol=0.2)
    # gusts are correlated over about L / V seconds and decorrelated well beyond it
    g = w[:, 1] - w[:, 1].mean()
    lag = int(1.0 / 0.05)
    far = int(60.0 / 0.05)
    r_near = np.corrcoef(g[:-lag], g[lag:])[0, 1]
    r_far = np.corrcoef(g[:-far], g[far:])[0, 1]
    assert r_near > 0.7 and abs(r_far) < 0.3
    np.testing.assert_allclose(
        gusts.velocity_ned(12.3, np.zeros(3)), sample_wind(gusts, [12.3], np.zeros(3))[0]
    )


def test_position_hold_in_gusts_stays_close() -> None:
    gusts = DrydenGusts(mean=ConstantWind(speed_m_s=5.0, from_deg=200.0), sigma_m_s=1.0, seed=1)
    v = Vehicle(Q4T, wind=gusts)
    v.arm()
    v.set_position_target((0.0, 0.0, 10.0), speed_m_s=2.0)
    v.advance(15.0)
    v.start_log(10)
    v.advance(30.0)
    pos = v.log_array()[:, 1:4]
    drift = np.linalg.norm(pos - [0.0, 0.0, -10.0], axis=1)
    assert 0.005 < drift.max() < 0.5  # it is pushed, and it holds


class _Scripted:
    """A wind without a vectorised method: sampled point by point."""

    def velocity_ned(self, t_s: float, pos_ned: np.ndarray) -> np.ndarray:
        return np.array([t_s, 0.0, 0.0])

    def describe(self) -> dict[str, object]:
        return {"model": "scripted"}


def test_any_wind_protocol_object_is_sampled() -> None:
    out = sample_wind(_Scripted(), [0.0, 1.0, 2.0], np.zeros(3))
    np.testing.assert_allclose(out[:, 0], [0.0, 1.0, 2.0])
