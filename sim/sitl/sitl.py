"""The simulator as a MAVLink 2 autopilot on a pymavlink connection (the only I/O in sim/).

`Sitl(autopilot, url)` owns one link (sim.sitl.link: `udpin:H:P`, `udpout:H:P`, `tcpin:H:P`,
`tcp:H:P`, several ground stations at once) and runs the loop: answer every received message
through `Autopilot.handle` (the answers go to the ground station that asked; STATUSTEXT to all),
advance simulated time `speedup` times faster than the wall clock in `tick_s` steps (as fast as
the flight model allows, never faster than asked) and send the telemetry that fell due to every
ground station. A loop that falls more than a second behind forgets the backlog instead of
flooding the link with stale telemetry. With a signing key it signs what it sends and drops
every unsigned or wrongly signed message.

`Sitl([ap1, ..., apK], url)` flies K vehicles (system ids 1..K, `build_fleet`) in one world
and on one clock, behind one link as K ArduCopter SITLs behind a MAVLink router look: each
vehicle sends its own heartbeat and telemetry with its own system id, and a received message
goes to the vehicle it addresses (target_system k), or to all (0 or no target; sim.sitl.routing);
each keeps its own mission, parameter and command state.

`build_autopilot(...)` assembles the vehicle: home, terrain from a DEM (planner.terrain), the
flight model (sim.vehicle's 6-DoF Vehicle when available, else the kinematic stand-in) and wind.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from planner.geo import GeoOrigin
from planner.terrain import Terrain
from sim.sitl.autopilot import Autopilot, AutopilotConfig
from sim.sitl.link import Transport
from sim.sitl.model import FlightModel, KinematicModel
from sim.sitl.routing import recipients
from sim.sitl.signing import SigningTimestampStore, StreamTimestamps, make_codec

__all__ = ["Sitl", "build_autopilot", "build_fleet", "warm_up"]

log = logging.getLogger(__name__)

_SIGNING_SAVE_S = 10.0  # how often the signing clock is stored (ArduPilot: every 30 s)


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


#: the SITL knows the terrain this far from home (m): a spraying drone's range, and a window
#: a regional DEM can be read in (planner.terrain refuses whole reads beyond 60 M cells)
TERRAIN_RANGE_M = 1000.0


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

        reach = TERRAIN_RANGE_M  # a regional DEM is read around home only
        terrain = load_dem(
            dem_path, home_lat_lon=home_lat_lon, area_enu=(-reach, -reach, reach, reach)
        )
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


def build_fleet(
    homes: Sequence[tuple[float, float]],
    *,
    dem_path: str | None = None,
    wind: object | None = None,
    model: str = "auto",
    config: AutopilotConfig | None = None,
) -> list[Autopilot]:
    """K vehicles for one SITL: vehicle k (1..K) boots at `homes[k-1]` with system id k
    (SYSID_THISMAV k), on the same DEM and in the same wind, as K ArduCopter SITL
    instances started with `--sysid k --home ...` are."""
    base = config or AutopilotConfig()
    return [
        build_autopilot(
            home_lat_lon=home,
            dem_path=dem_path,
            wind=wind,
            model=model,
            config=replace(base, system_id=k),
        )
        for k, home in enumerate(homes, start=1)
    ]


def warm_up(autopilot: Autopilot) -> None:
    """Advance the flight model by one millisecond on the ground: a compiled model (numba)
    compiles now rather than inside the loop, where the vehicle would fall silent."""
    autopilot.model.advance(0.001)


#: messages every ground station gets even when they answer one (ArduPilot: all channels).
_TO_ALL = frozenset({"STATUSTEXT", "HEARTBEAT"})


class Sitl:
    """Runs an Autopilot on a MAVLink link; `start()` in a thread or `run()` in place."""

    def __init__(
        self,
        autopilot: Autopilot | Sequence[Autopilot],
        url: str,
        *,
        speedup: float = 1.0,
        signing_key: bytes | None = None,
        signing_state: str | os.PathLike[str] | None = None,
        tick_s: float = 0.05,
        max_step_s: float = 0.05,
    ) -> None:
        if not speedup > 0.0:
            raise ValueError(f"speed-up must be > 0, got {speedup}")
        fleet = [autopilot] if isinstance(autopilot, Autopilot) else list(autopilot)
        if not fleet:
            raise ValueError("the SITL needs at least one vehicle")
        sysids = [ap.config.system_id for ap in fleet]
        if len(set(sysids)) != len(sysids):
            raise ValueError(f"two vehicles share a system id: {sysids}")
        self.ap = fleet[0]
        self.fleet: tuple[Autopilot, ...] = tuple(fleet)
        self.url = url
        self.speedup = speedup
        self.tick_s = tick_s
        self.max_step_s = max_step_s
        self.signing_key = signing_key
        self.signing_store = (
            SigningTimestampStore(signing_state) if signing_key and signing_state else None
        )
        self._streams: StreamTimestamps = {}
        self._unsendable: set[str] = set()
        self._packers: dict[int, Any] = {}
        for ap in self.fleet:  # each vehicle packs (and signs) with its own system id
            mav = self._new_mav(sign=True, config=ap.config)
            self._packers[ap.config.system_id] = mav
            ap.mav = ap.server.mav = ap.params.mav = mav
        self.mav: Any = self._packers[self.ap.config.system_id]
        self.link = Transport(url, lambda: self._new_mav(sign=False))
        self._sysid, self._compid = self.ap.config.system_id, self.ap.config.component_id
        self.stop_event = threading.Event()
        self.rejected = 0
        self.received = 0
        self.sent = 0
        self.skipped_s = 0.0  # simulated seconds of backlog forgotten because the loop lagged
        self._thread: threading.Thread | None = None

    def _new_mav(self, *, sign: bool, config: AutopilotConfig | None = None) -> Any:
        """A MAVLink 2 packer (sign=True: signs what it packs) or a per-peer parser. Parsers
        check a signature before its timestamp counts (sim.sitl.signing) and share one
        table of stream timestamps, so a packet replayed from another address is still old."""
        cfg = config or self.ap.config
        mav = make_codec(
            cfg.system_id, cfg.component_id, key=self.signing_key, sign_outgoing=sign,
            timestamp=self.signing_store.load() if self.signing_store is not None else None,
        )  # fmt: skip
        if not sign:
            mav.share_streams(self._streams)
        return mav

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> Sitl:
        """Run in a daemon thread (the flight model is compiled first, here, if it must be)."""
        self.warm_up()
        self._thread = threading.Thread(target=self.run, name="sitl", daemon=True)
        self._thread.start()
        return self

    def warm_up(self) -> None:
        for ap in self.fleet:
            warm_up(ap)

    def stop(self, timeout_s: float = 5.0) -> None:
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self.save_signing_clock()
        with contextlib.suppress(OSError):
            self.link.close()

    def save_signing_clock(self) -> None:
        """Move the signing clock to the latest genuine timestamp heard and store it."""
        if self.signing_key is None:
            return
        heard = max(self._streams.values(), default=0)
        latest = max([heard, *(m.signing.timestamp for m in self._packers.values())])
        for mav in self._packers.values():
            mav.signing.timestamp = latest
        if self.signing_store is not None:
            self.signing_store.save(latest)

    def __enter__(self) -> Sitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- loop ---------------------------------------------------------------------------------
    def _pack(self, msg: Any, mav: Any) -> bytes:
        buf = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        self.sent += 1
        return buf

    def _send(self, msgs: list[Any], peer: object = None, ap: Autopilot | None = None) -> None:
        """Send `ap`'s messages (packed with its system id) to `peer` (None: every ground
        station); STATUSTEXT and HEARTBEAT always to all."""
        if not msgs:
            return
        mav = self._packers[(ap or self.ap).config.system_id]
        everyone = self.link.peers()
        for msg in msgs:
            to_all = peer is None or msg.get_type() in _TO_ALL
            targets = everyone if to_all else [peer]
            if not targets:
                continue
            try:
                self.link.broadcast(self._pack(msg, mav), targets)
            except Exception as exc:  # an unpackable message must never take the vehicle down
                kind = msg.get_type()
                if kind not in self._unsendable:  # once per kind, not 50 tracebacks a second
                    self._unsendable.add(kind)
                    log.warning("cannot send %s (a value out of its field's range?): %s",
                                kind, exc)  # fmt: skip

    def _send_params(self) -> None:
        for ap in self.fleet:
            for msg, requester in ap.params.due(time.monotonic()):
                self._send([msg], requester, ap)

    def _receive(self, timeout_s: float) -> int:
        """Handle every message waiting (blocking up to `timeout_s` for the first): each goes
        to the vehicles it is addressed to (sim.sitl.routing), which answer the peer that
        sent it."""
        handled = 0
        sysids = [ap.config.system_id for ap in self.fleet]
        for msg, peer in self.link.receive(timeout_s):
            if msg.get_type() == "BAD_DATA":
                self.rejected += 1
                continue
            self.received += 1
            handled += 1
            for index in recipients(msg, sysids):
                ap = self.fleet[index]
                ap.params.requester = peer
                try:
                    self._send(ap.handle(msg, time.monotonic()), peer, ap)
                except Exception:  # a malformed message must never take the vehicle down
                    log.exception("error handling %s", msg.get_type())
        self._send_params()
        return handled

    def run(self, until: Callable[[Autopilot], bool] | None = None) -> None:
        """Run until `stop()` (or until `until(autopilot)` is True)."""
        wall0 = time.monotonic()
        sim0 = self.ap.t_s
        clock_saved_s = wall0
        while not self.stop_event.is_set():
            if until is not None and until(self.ap):
                return
            now = time.monotonic()
            if now - clock_saved_s > _SIGNING_SAVE_S:
                clock_saved_s = now
                self.save_signing_clock()
            lag_s = sim0 + (now - wall0) * self.speedup - self.ap.t_s
            if lag_s > max(1.0 * self.speedup, 4.0 * self.tick_s):
                # more than a second of wall time behind (a pause, a slow model): forget the
                # backlog rather than replay it as a burst of stale telemetry
                self.skipped_s += lag_s - self.tick_s
                wall0, sim0 = now, self.ap.t_s - self.tick_s
                lag_s = self.tick_s
            if lag_s < self.tick_s:
                self._receive(min((self.tick_s - lag_s) / self.speedup, 0.02))
                continue
            self._receive(0.0)
            budget_end = now + 0.005  # answer the link at least every 5 ms of wall time
            while lag_s >= self.tick_s and time.monotonic() < budget_end:
                dt = min(self.tick_s, self.max_step_s)
                for ap in self.fleet:  # one clock for every vehicle of the world
                    self._send(ap.step(dt, time.monotonic()), None, ap)
                lag_s -= dt
