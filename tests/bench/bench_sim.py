"""Benchmark: the compiled 6-DoF simulation core against a plain-numpy per-step version of the
same model, on the paper's 30-target hillside vineyard at 5 m/s (1 kHz RK4).

* compiled: `sim.loop.run` for the whole mission (control + guidance + RK4 + contact checks +
  energy + logging), CPU time of this process (time.process_time) and wall time;
* numpy: the same equations written per step with numpy arrays (rotation matrix, np.cross,
  np.linalg.solve for the allocation, Python PIDs) and the same guidance function run as plain
  Python, for the first `NUMPY_SECONDS` of the mission; the two trajectories are compared to show
  it is the same model.

`main()` prints a table and writes bench-out/sim.json. Fixed seeds throughout.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "sim"))

from sim_scenarios import vineyard  # noqa: E402

from sim.control import Gains  # noqa: E402
from sim.guidance import GuidancePath, build_path, reference_update  # noqa: E402
from sim.loop import run  # noqa: E402
from sim.metrics import validation_metrics  # noqa: E402
from sim.params import Q4T, Airframe  # noqa: E402
from sim.state import GRAVITY_M_S2  # noqa: E402

NUMPY_SECONDS = 10.0
DT_S = 0.001


class NumpyQuad:
    """The paper's model and controller, one numpy step at a time (no numba)."""

    def __init__(self, af: Airframe, gains: Gains, path: GuidancePath, start_ned: np.ndarray):
        self.af = af
        self.g = gains
        self.m = af.mass_kg(af.tank_capacity_l)
        self.j = np.diag(af.inertia_kg_m2(af.tank_capacity_l))
        self.kd = np.array(af.drag_n_s_m)
        self.x = np.zeros(16)
        self.x[:3] = start_ned
        self.i_ne = np.zeros(2)
        self.i_d = 0.0
        self.i_att = np.zeros(3)
        self.prev_rates: np.ndarray | None = None
        self.path = path
        self.gs = np.zeros(5)
        self.wp_min = np.full(len(path.wp_ned), np.inf)
        self.ref = start_ned.copy()
        self.vref = np.zeros(3)
        self.aref = np.zeros(3)
        b = np.array([1.0, 1.0, 1.0, 1.0])
        self.alloc = np.array(
            [b, [0, -af.arm_m, 0, af.arm_m], [af.arm_m, 0, -af.arm_m, 0],
             (af.k_torque_n_m_s2 / af.k_thrust_n_s2) * np.array([1, -1, 1, -1])]
        )  # fmt: skip

    def rotation(self, phi: float, theta: float, psi: float) -> np.ndarray:
        cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                                  math.cos(psi), math.sin(psi))  # fmt: skip
        rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
        ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
        rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
        return rz @ ry @ rx

    def deriv(self, x: np.ndarray) -> np.ndarray:
        af = self.af
        w = x[12:16]
        f = af.k_thrust_n_s2 * w**2
        u1 = f.sum()
        tau = np.array([af.arm_m * (f[3] - f[1]), af.arm_m * (f[0] - f[2]),
                        af.k_torque_n_m_s2 * np.dot([1, -1, 1, -1], w**2)])  # fmt: skip
        phi, theta, psi = x[6:9]
        force = self.rotation(phi, theta, psi) @ np.array([0.0, 0.0, -u1])
        force += np.array([0.0, 0.0, self.m * GRAVITY_M_S2]) - self.kd * x[3:6]
        om = x[9:12]
        h_r = np.array([0.0, 0.0, -af.rotor_inertia_kg_m2 * np.dot([1, -1, 1, -1], w)])
        om_dot = np.linalg.solve(self.j, tau - np.cross(om, h_r) - np.cross(om, self.j @ om))
        kin = np.array(
            [[1, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
             [0, math.cos(phi), -math.sin(phi)],
             [0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)]]
        )  # fmt: skip
        return np.concatenate([x[3:6], force / self.m, kin @ om, om_dot])

    def control(self, dt: float, outer: bool) -> np.ndarray:
        g, af, x = self.g, self.af, self.x
        fmin = af.k_thrust_n_s2 * af.rotor_min_rad_s**2
        fmax = af.k_thrust_n_s2 * af.rotor_max_rad_s**2
        if outer:  # position and altitude loops at the guidance rate (5 steps), as compiled
            self.outer(5 * dt, fmin, fmax)
        th, ph, ad = self.th, self.ph, self.ad
        psi = x[8]
        cos_tilt = max(math.cos(x[6]) * math.cos(x[7]), g.min_tilt_cos)
        u1 = float(np.clip(self.m * (GRAVITY_M_S2 - ad) / cos_tilt, 4 * fmin, 4 * fmax))
        e_att = np.array([ph - x[6], th - x[7], (0.0 - psi + math.pi) % (2 * math.pi) - math.pi])
        small = np.where(np.abs(e_att) < 0.035, e_att, 0.0)  # integrator zone, as compiled
        self.i_att = np.clip(self.i_att + small * dt, -1.0, 1.0)
        kp = np.array([g.att_kp, g.att_kp, g.yaw_kp])
        ki = np.array([g.att_ki, g.att_ki, g.yaw_ki])
        rate_cmd = kp * e_att + np.clip(ki * self.i_att, -g.att_i_max_rad_s, g.att_i_max_rad_s)
        rmax = np.array([g.max_rate_rad_s, g.max_rate_rad_s, g.max_yaw_rate_rad_s])
        rate_cmd = np.clip(rate_cmd, -rmax, rmax)
        rates = x[9:12]
        d_rates = np.zeros(3) if self.prev_rates is None else (rates - self.prev_rates) / dt
        self.prev_rates = rates.copy()
        kpr = np.array([g.rate_kp, g.rate_kp, g.yaw_rate_kp])
        torque = np.diag(self.j) * (kpr * (rate_cmd - rates) - g.rate_kd * d_rates)
        forces = np.linalg.solve(self.alloc, np.array([u1, *torque]))
        return np.sqrt(np.clip(forces, fmin, fmax) / af.k_thrust_n_s2)

    def outer(self, dt: float, fmin: float, fmax: float) -> None:
        g, x = self.g, self.x
        tilt = math.radians(g.max_tilt_deg)
        psi = x[8]
        rot = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])
        e = self.ref - x[:3]
        ev = self.vref - x[3:6]
        ib = rot @ self.i_ne
        a = (g.pos_kp * (rot @ e[:2]) + np.clip(g.pos_ki * ib, -g.pos_i_max_m_s2, g.pos_i_max_m_s2)
             + g.pos_kd * (rot @ ev[:2]) + rot @ self.aref[:2])  # fmt: skip
        th_raw = math.atan2(-a[0], GRAVITY_M_S2)
        th = float(np.clip(th_raw, -tilt, tilt))
        ph_raw = math.atan2(a[1] * math.cos(th), GRAVITY_M_S2)
        ph = float(np.clip(ph_raw, -tilt, tilt))
        if (
            e[0] ** 2 + e[1] ** 2 < 4.0
            and ev[0] ** 2 + ev[1] ** 2 < 1.0
            and (th, ph) == (th_raw, ph_raw)
        ):
            self.i_ne = np.clip(self.i_ne + e[:2] * dt, -g.pos_i_max_m_s2 / g.pos_ki,
                                g.pos_i_max_m_s2 / g.pos_ki)  # fmt: skip
        ad = (g.alt_kp * e[2] + np.clip(g.alt_ki * self.i_d, -g.alt_i_max_m_s2, g.alt_i_max_m_s2)
              + g.alt_kd * ev[2] + self.aref[2])  # fmt: skip
        cos_tilt = max(math.cos(x[6]) * math.cos(x[7]), g.min_tilt_cos)
        u1 = self.m * (GRAVITY_M_S2 - ad) / cos_tilt
        if 4 * fmin < u1 < 4 * fmax:
            lim = g.alt_i_max_m_s2 / g.alt_ki
            self.i_d = float(np.clip(self.i_d + e[2] * dt, -lim, lim))
        self.th, self.ph, self.ad = th, ph, ad

    def step(self, t_s: float, dt: float) -> None:
        p = self.path
        if round(t_s / dt) % 5 == 0:
            reference_update.py_func(
                p.points_ned, p.s_m, p.speed_m_s, p.wp_ned, p.wp_s_m, p.wp_accept_m, p.wp_hold_s,
                p.wp_spray_l_s, p.wp_stop, p.wp_next_stop, self.wp_min, self.gs, self.x, 5 * dt,
                0.2, 3.0, self.ref, self.vref, self.aref,
            )  # fmt: skip
            self.ref -= self.vref * 4 * dt
        else:
            self.ref += self.vref * dt
        on_ground = self.x[5] >= 0.0 and -self.x[2] <= 1e-9 + self.ground
        idle = on_ground and self.ref[2] > self.x[2] - 0.2
        if idle:
            w = np.full(4, self.af.rotor_min_rad_s)
            self.flying = False
        else:
            w = self.control(dt, round(t_s / dt) % 5 == 0 or not self.flying)
            self.flying = True
        self.x[12:16] = w
        x = self.x
        k1 = self.deriv(x)
        k2 = self.deriv(np.concatenate([x[:12] + 0.5 * dt * k1, w]))
        k3 = self.deriv(np.concatenate([x[:12] + 0.5 * dt * k2, w]))
        k4 = self.deriv(np.concatenate([x[:12] + dt * k3, w]))
        x[:12] += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if -x[2] < self.ground:  # standing on the start pad
            x[2] = -self.ground
            x[3:12] = 0.0

    ground = 0.0
    flying = False
    th = ph = ad = 0.0


def main() -> dict[str, object]:
    terrain, wps = vineyard(Path(tempfile.mkdtemp(prefix="bench-sim-")), n_targets=30, hold_s=2.0)
    run(Q4T, wps[:3], terrain=terrain, max_time_s=2.0)  # compile (or load the cache)
    best_cpu = math.inf
    flight = None
    for _ in range(5):  # best of 5: the machine is shared
        c0, w0 = time.process_time(), time.perf_counter()
        flight = run(Q4T, wps, terrain=terrain, log_every=10)
        cpu = time.process_time() - c0
        wall = time.perf_counter() - w0
        best_cpu = min(best_cpu, cpu)
    assert flight is not None
    metrics = validation_metrics(flight, terrain=terrain)
    steps = round(flight.sim_time_s / DT_S)
    compiled_us = best_cpu / steps * 1e6

    start = np.array(
        [
            wps[0].pos_enu[0],
            wps[0].pos_enu[1],
            float(terrain.height_at(np.array(wps[0].pos_enu[:2]))),
        ]
    )
    path = build_path(wps, start_enu=start, land_ground_up_m=None)
    quad = NumpyQuad(Q4T, Gains(), path, np.array([start[1], start[0], -start[2]]))
    quad.ground = float(start[2])
    n_np = round(NUMPY_SECONDS / DT_S)
    traj = np.empty((n_np, 3))
    c0 = time.process_time()
    for i in range(n_np):
        quad.step(i * DT_S, DT_S)
        traj[i] = quad.x[:3]
    numpy_cpu = time.process_time() - c0
    numpy_us = numpy_cpu / n_np * 1e6
    # the compiled log, at the same instants (every 10 steps)
    k = min(len(flight.t_s), n_np // 10)
    compiled_ned = np.stack(
        [flight.pos_enu[:k, 1], flight.pos_enu[:k, 0], -flight.pos_enu[:k, 2]], 1
    )
    numpy_at_log = traj[9::10][:k]
    deviation = float(np.max(np.linalg.norm(compiled_ned - numpy_at_log, axis=1)))

    result: dict[str, object] = {
        "mission": "hillside vineyard, 30 targets (2 s hover), 5 m/s, Q4T-like 5 kg, 1 kHz RK4",
        "sim_time_s": flight.sim_time_s,
        "steps": steps,
        "compiled_cpu_s": round(best_cpu, 4),
        "compiled_wall_s": round(wall, 4),
        "compiled_us_per_step": round(compiled_us, 3),
        "compiled_real_time_factor": round(flight.sim_time_s / best_cpu, 1),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpus": os.cpu_count(),
        "numpy_us_per_step": round(numpy_us, 2),
        "numpy_real_time_factor": round(1e6 / numpy_us / 1000.0, 2),
        "speedup_vs_numpy": round(numpy_us / compiled_us, 1),
        "numpy_vs_compiled_max_deviation_m": round(deviation, 6),
        "numpy_seconds_compared": NUMPY_SECONDS,
        "completed": metrics["completed"],
        "max_cross_track_m": metrics["max_cross_track_m"],
        "min_terrain_clearance_m": metrics["min_terrain_clearance_m"],
        "energy_wh": metrics["energy_wh"],
    }
    print(f"{'quantity':40s} value")
    for key, value in result.items():
        print(f"{key:40s} {value}")
    out = ROOT / "bench-out"
    out.mkdir(exist_ok=True)
    (out / "sim.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return result


if __name__ == "__main__":
    main()
