"""The simulator as a MAVLink 2 autopilot on a pymavlink connection (the only I/O in sim/).

`Sitl(autopilot, url)` owns one pymavlink connection (`udpin:H:P`, `udpout:H:P`, `tcpin:H:P`,
`tcp:H:P`) and runs the loop: answer every received message through `Autopilot.handle`, advance
simulated time `speedup` times faster than the wall clock in `tick_s` steps (as fast as the flight
model allows, never faster than asked) and send the telemetry that fell due. With a signing key
it signs what it sends and drops every unsigned or wrongly signed message.

`build_autopilot(...)` assembles the vehicle: home, terrain from a DEM (planner.terrain), the
flight model (sim.vehicle's 6-DoF Vehicle when available, else the kinematic stand-in) and wind.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from planner.geo import GeoOrigin
from planner.terrain import Terrain
from sim.sitl_autopilot import Autopilot, AutopilotConfig
from sim.sitl_model import FlightModel, KinematicModel

__all__ = ["Sitl", "build_autopilot"]

log = logging.getLogger(__name__)


def _six_dof_model(
    terrain: Terrain | None, solid: object, wind: object, start: np.ndarray
) -> FlightModel | None:
    try:
        from sim.vehicle import make_vehicle  # the simulator engineer's 6-DoF model
    except ImportError:
        return None
    kwargs: dict[str, Any] = {"terrain": terrain, "start_enu": start}
    if wind is not None:
        kwargs["wind"] = wind
    if solid is not None:
        kwargs["solid"] = solid
    model: FlightModel = make_vehicle(**kwargs)
    return model


def build_autopilot(
    *,
    home_lat_lon: tuple[float, float],
    dem_path: str | None = None,
    terrain: Terrain | None = None,
    solid: object | None = None,
    wind: object | None = None,
    model: str = "auto",
    config: AutopilotConfig | None = None,
) -> Autopilot:
    """The SITL vehicle at home on the DEM's terrain (`dem_path`, or a Terrain anchored at home).

    `model` is "auto" (the 6-DoF model when sim/vehicle.py is there), "6dof" or "kinematic";
    `solid` (a planner VoxelGrid) lets the 6-DoF model detect collisions with obstacles.
    """
    if terrain is None and dem_path is not None:
        from planner.terrain import load_dem

        terrain = load_dem(dem_path, home_lat_lon=home_lat_lon)
    ground: Callable[[float, float], float] | None = None
    if terrain is not None:
        home = terrain.origin
        t = terrain

        def ground(x_m: float, y_m: float) -> float:
            return float(t.height_at(np.array([x_m, y_m])))
    else:
        home = GeoOrigin(lat_deg=home_lat_lon[0], lon_deg=home_lat_lon[1], alt_m=0.0)

    h0 = ground(0.0, 0.0) if ground is not None else 0.0
    start = np.array([0.0, 0.0, h0 if math.isfinite(h0) else 0.0])
    flight: FlightModel | None = None
    if model in ("auto", "6dof"):
        flight = _six_dof_model(terrain, solid, wind, start)
        if flight is None and model == "6dof":
            raise RuntimeError("the 6-DoF vehicle model (sim/vehicle.py) is not available")
    elif model != "kinematic":
        raise ValueError(f"unknown flight model {model!r}: use auto, 6dof or kinematic")
    if flight is None:
        flight = KinematicModel(start_enu=start, ground_m=ground)
    log.info("SITL flight model: %s", type(flight).__name__)
    return Autopilot(flight, home, config=config, ground_m=ground)


class Sitl:
    """Runs an Autopilot on a MAVLink connection; `start()` in a thread or `run()` in place."""

    def __init__(
        self,
        autopilot: Autopilot,
        url: str,
        *,
        speedup: float = 1.0,
        signing_key: bytes | None = None,
        tick_s: float = 0.05,
        max_step_s: float = 0.05,
    ) -> None:
        if not speedup > 0.0:
            raise ValueError(f"speed-up must be > 0, got {speedup}")
        self.ap = autopilot
        self.url = url
        self.speedup = speedup
        self.tick_s = tick_s
        self.max_step_s = max_step_s
        cfg = autopilot.config
        self.conn: Any = mavutil.mavlink_connection(
            url, source_system=cfg.system_id, source_component=cfg.component_id,
            dialect="ardupilotmega", input=url.startswith(("udpin", "tcpin")),
        )  # fmt: skip
        # mavutil picks the MAVLink 1 dialect unless an environment variable is set; speak 2.
        self.conn.mav = mavlink2.MAVLink(
            self.conn, srcSystem=cfg.system_id, srcComponent=cfg.component_id
        )
        self.conn.mav.robust_parsing = True
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.conn.first_byte = False
        self.ap.mav = self.conn.mav
        self.ap.server.mav = self.conn.mav
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=None)
        self.stop_event = threading.Event()
        self.rejected = 0
        self.received = 0
        self.sent = 0
        self._thread: threading.Thread | None = None

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> Sitl:
        """Run in a daemon thread (the flight model is compiled first, here, if it must be)."""
        self.warm_up()
        self._thread = threading.Thread(target=self.run, name="sitl", daemon=True)
        self._thread.start()
        return self

    def warm_up(self) -> None:
        """Advance the flight model by one millisecond on the ground: a compiled model (numba)
        compiles now rather than inside the loop, where the vehicle would fall silent."""
        self.ap.model.advance(0.001)

    def stop(self, timeout_s: float = 5.0) -> None:
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        with contextlib.suppress(OSError):
            self.conn.close()

    def __enter__(self) -> Sitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- loop ---------------------------------------------------------------------------------
    def _send(self, msgs: list[Any]) -> None:
        for msg in msgs:
            try:
                self.conn.mav.send(msg)
                self.sent += 1
            except OSError as exc:  # no peer yet / peer gone: keep flying
                log.debug("send failed: %s", exc)

    def _receive(self, timeout_s: float) -> int:
        """Handle every message waiting (blocking up to `timeout_s` for the first)."""
        handled = 0
        block = timeout_s > 0.0
        while True:
            try:
                if block:
                    msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
                    block = False
                else:
                    msg = self.conn.recv_msg()
            except OSError as exc:
                log.debug("receive failed: %s", exc)
                return handled
            if msg is None:
                return handled
            if msg.get_type() == "BAD_DATA":
                self.rejected += 1
                continue
            self.received += 1
            handled += 1
            try:
                self._send(self.ap.handle(msg, time.monotonic()))
            except Exception:  # a malformed message must never take the vehicle down
                log.exception("error handling %s", msg.get_type())

    def run(self, until: Callable[[Autopilot], bool] | None = None) -> None:
        """Run until `stop()` (or until `until(autopilot)` is True)."""
        wall0 = time.monotonic()
        sim0 = self.ap.t_s
        while not self.stop_event.is_set():
            if until is not None and until(self.ap):
                return
            now = time.monotonic()
            lag_s = sim0 + (now - wall0) * self.speedup - self.ap.t_s
            if lag_s < self.tick_s:
                self._receive(min((self.tick_s - lag_s) / self.speedup, 0.02))
                continue
            self._receive(0.0)
            budget_end = now + 0.005  # answer the link at least every 5 ms of wall time
            while lag_s >= self.tick_s and time.monotonic() < budget_end:
                dt = min(self.tick_s, self.max_step_s)
                self._send(self.ap.step(dt, time.monotonic()))
                lag_s -= dt
