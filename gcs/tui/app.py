"""SprayGcsApp: the operator's one screen (inputs, parameters, map, sorties, save/validate/upload).

Attributes down, messages up: the app owns the state (the loaded inputs, the last plan), runs
every blocking job (reading files, planning, validation, pymavlink) in a thread worker, and the
worker reports with a message; the handlers set widget attributes. Typed errors (PlanningError,
GcsError) end up as one-line error notifications, never as a traceback.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import tempfile
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from textual import events
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.css.query import NoMatches
from textual.notifications import SeverityLevel
from textual.timer import Timer
from textual.widgets import Button, DataTable, Footer, Header, Input, Label, Log, Static

from gcs.errors import GcsError
from gcs.mavlink.connection import parse_connection
from gcs.mission.items import Mission
from gcs.mission.planning import PlanRequest
from gcs.tui import jobs
from gcs.tui.fly_job import ACTIONS, FlightControl, FlightView
from gcs.tui.map_raster import View
from gcs.tui.messages import (
    FlightUpdate,
    InputsLoaded,
    LogLine,
    PlanFinished,
    TaskFailed,
    TaskFinished,
    TaskProgress,
)
from gcs.tui.mission_rows import mission_rows
from gcs.tui.montecarlo_job import McOutcome, McRequest, monte_carlo_request, summary_lines
from gcs.tui.params import plan_request
from gcs.tui.validation import validation_available
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from gcs.tui.widgets.flight_panel import FlightPanel
from gcs.tui.widgets.help_screen import HelpScreen
from gcs.tui.widgets.inputs_form import InputsForm
from gcs.tui.widgets.mission_list import MissionList
from gcs.tui.widgets.montecarlo_panel import MonteCarloPanel
from gcs.tui.widgets.params_form import ParamsForm
from gcs.tui.widgets.plan_summary import PlanSummary, totals_text
from gcs.tui.workers import OPERATOR_ERRORS, WorkerApp

log = logging.getLogger(__name__)

SMALL_WIDTH = 110  # columns below which the side panel folds away and the map comes first
SMALL_HEIGHT = 30  # rows below which the event log starts folded (l shows it)
ITEMS_WIDTH = 160  # columns below which the mission item list starts folded (i shows it)
EVENT_LINES = 500
#: rows from which the Monte-Carlo summary sits below the sorties instead of in their place
#: (map 10 + legend 1 + sorties 14 + summary 11 + event log 6 + header and footer 2)
BOTH_PANELS_HEIGHT = 44
CONFIRM_S = 3.0  # a flight key pressed twice within this many seconds acts
#: keys for the ground only (hidden and inactive while a flight is watched: a new plan, demo or
#: upload under a flying vehicle would pull the map and the mission list from under it)
GROUND_ACTIONS = frozenset(
    {"plan", "save", "validate", "upload", "fly", "fly_all", "demo", "montecarlo"}
)
IN_FLIGHT = frozenset({"flight_action"})  # hidden and inactive when no flight is watched


class SprayGcsApp(WorkerApp):
    """`gcs tui`. With no DEM/targets given it starts with the demo vineyard loaded."""

    CSS_PATH = "app.tcss"
    TITLE = "spray-gcs"
    AUTO_FOCUS = None
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("p", "plan", "plan"),
        Binding("s", "save", "save"),
        Binding("v", "validate", "validate"),
        Binding("u", "upload", "upload"),
        Binding("f", "fly", "fly"),
        Binding("F,shift+f", "fly_all", "fly all drones", show=False),
        Binding("M,shift+m", "montecarlo", "monte-carlo", show=False),
        Binding("o", "toggle_montecarlo", "monte-carlo summary", show=False),
        Binding("r", "flight_action('rtl')", "RTL"),
        Binding("b", "flight_action('pause')", "pause"),
        Binding("g", "flight_action('continue')", "go on"),
        Binding("n", "flight_action('land')", "land"),
        Binding("d", "demo", "demo", show=False),
        Binding("c", "cancel", "cancel"),
        Binding("m", "toggle_side", "side"),
        Binding("i", "toggle_items", "items"),
        Binding("right_square_bracket", "next_drone(1)", "next drone", show=False),
        Binding("left_square_bracket", "next_drone(-1)", "previous drone", show=False),
        Binding("l", "toggle_log", "log"),
        Binding("question_mark", "help", "help"),
        Binding("plus,equals_sign", "zoom(2)", "zoom in", show=False),
        Binding("minus", "zoom(0.5)", "zoom out", show=False),
        Binding("0", "zoom(0)", "whole field", show=False),
        Binding("escape", "leave_field", "leave field", show=False),
        Binding("q", "quit", "quit", show=False),  # the footer fits 80 columns; ? lists it
    ]

    def __init__(
        self,
        *,
        dem: Path | None = None,
        targets: Path | None = None,
        obstacles: Path | None = None,
        home: str = "",
        mission_path: str = "mission.plan",
        connect: str = "udpin:0.0.0.0:14550",
    ) -> None:
        super().__init__()
        self._initial = {
            "dem": str(dem or ""), "targets": str(targets or ""),
            "obstacles": str(obstacles or ""), "home": home,
        }  # fmt: skip
        self._mission_path = mission_path
        self._connect = connect
        self._demo_dir: tempfile.TemporaryDirectory[str] | None = None
        self.inputs_loaded: InputsLoaded | None = None
        self.planned: jobs.Planned | None = None
        self.busy: set[str] = set()
        self.validation: dict[str, Any] | None = None
        self._small = False
        self._narrow = False
        self.errors: list[str] = []  # every error line shown, oldest first
        self.events: list[str] = []  # every notification, "HH:MM:SS severity: text"
        self.flight: FlightView | None = None  # the last telemetry of the flight watched
        self.sim_flight: FlightView | None = None  # the same of the validation flight
        self.flights: dict[int, FlightView] = {}  # the last view of each drone (0: a single one)
        self._tracks: dict[int, list[tuple[float, float]]] = {}  # flown xy of each drone
        self._fleet = False  # the flight watched is every drone of the plan at once
        self._armed_action: tuple[str, float] | None = None  # first press of a flight key
        self.montecarlo: McOutcome | None = None  # the last Monte-Carlo summary
        self._mc_job: tuple[int, McRequest, float, int] | None = None  # drone, asked, t0, done
        self._mc_timer: Timer | None = None
        self._mc_plan: jobs.Planned | None = None  # the plan the Monte-Carlo runs fly

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="body"):
            with VerticalScroll(id="side"):
                yield Label("Inputs", classes="section")
                yield InputsForm(self._initial, id="inputs")
                yield Label("Planning", classes="section")
                yield ParamsForm(id="params")
                yield Label("Mission", classes="section")
                yield ActionsPanel(
                    mission_path=self._mission_path, connect=self._connect, id="actions"
                )
            with Vertical(id="main"):
                yield FieldMap(id="map")
                yield Static("", id="legend")
                yield FlightPanel("", id="flight")
                yield PlanSummary(id="summary")
                yield MonteCarloPanel(id="montecarlo")
                yield Log(id="events", max_lines=EVENT_LINES)
            yield MissionList(id="items")
        yield Footer(compact=True, show_command_palette=False)  # every key fits in 80 columns

    def notify(
        self,
        message: str,
        *,
        title: str = "",
        severity: SeverityLevel = "information",
        timeout: float | None = None,
        markup: bool = True,
    ) -> None:
        """A notification that also stays in the event log (notifications fade away)."""
        line = f"{time.strftime('%H:%M:%S')} {severity}: {message}"
        self.events.append(line)
        with contextlib.suppress(NoMatches):  # before compose, or while the app is closing
            self.query_one("#events", Log).write_line(line)
        super().notify(message, title=title, severity=severity, timeout=timeout, markup=markup)

    def on_resize(self, event: events.Resize) -> None:
        self._fit(event.size.width, event.size.height)
        self.call_after_refresh(self._redraw_montecarlo)

    def _fit(self, width: int, height: int) -> None:
        """Below SMALL_WIDTH columns the map comes first: the side panel folds away (m shows
        it); below SMALL_HEIGHT rows the event log starts folded (l shows it); below
        ITEMS_WIDTH the mission item list does (i shows it)."""
        small = width < SMALL_WIDTH
        if small != self._small:
            self._small = small
            self.query_one("#side").set_class(small, "-hidden")
            self.query_one("#events").set_class(height < SMALL_HEIGHT, "-hidden")
        narrow = width < ITEMS_WIDTH
        if narrow != self._narrow:
            self._narrow = narrow
            self.query_one("#items").set_class(narrow, "-hidden")

    def on_mount(self) -> None:
        self._fit(self.size.width, self.size.height)
        given = [k for k in ("dem", "targets", "obstacles") if self._initial[k]]
        if self._initial["dem"] and self._initial["targets"]:
            self._load_from_form()
        elif given:  # keep what the operator gave rather than replace it by the demo
            self.error("give both --dem and --targets (or neither, for the demo vineyard)")
        else:
            self.action_demo()

    def on_unmount(self) -> None:
        self._cancel.set()
        self._mc_cancel.set()  # a Monte-Carlo stops at the end of its current run
        self.remove_demo_folder()

    def remove_demo_folder(self) -> None:
        """Delete the temporary demo folder, if one was made (safe to call more than once)."""
        if self._demo_dir is not None:
            self._demo_dir.cleanup()
            self._demo_dir = None

    # -- helpers ---------------------------------------------------------------------------

    def error(self, text: str) -> None:
        """One line for the operator, as an error notification."""
        log.info("error shown: %s", text)
        self.errors.append(text)
        self.notify(text, severity="error", timeout=8)

    def _start(self, task: str) -> bool:
        if task in self.busy:
            self.notify(f"{task} is already running", severity="warning")
            return False
        self.busy.add(task)
        if task in ("plan", "load"):
            self.query_one(FieldMap).loading = True
        if task == "fly":
            self.refresh_bindings()
            # a short terminal gives the sorties' rows to the map while the vehicle flies
            self.query_one(PlanSummary).set_class(self.size.height < SMALL_HEIGHT, "-hidden")
        return True

    def _done(self, task: str) -> None:
        self.busy.discard(task)
        if not self.busy & {"plan", "load"}:
            self.query_one(FieldMap).loading = False
        if task == "fly":
            self.refresh_bindings()
            self.query_one(PlanSummary).remove_class("-hidden")

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """The footer and the keys follow the phase: flight keys (RTL, pause, continue, land)
        only while a flight is watched, planning and upload keys only on the ground."""
        flying = "fly" in self.busy
        if action in IN_FLIGHT:
            return flying
        if action in GROUND_ACTIONS:
            return not flying
        if action == "next_drone":  # in a fleet flight: whose HUD and item list are shown
            return not flying or self._fleet
        return True

    def _confirmed(self, action: str, what: str | None = None) -> bool:
        """True at the second press of the same key within CONFIRM_S; the first one asks (to
        `what`, by default the flight action's words)."""
        now = time.monotonic()
        first = self._armed_action
        if first is not None and first[0] == action and now - first[1] <= CONFIRM_S:
            self._armed_action = None
            return True
        self._armed_action = (action, now)
        what = ACTIONS[action] if what is None else what
        self.notify(f"press again within {CONFIRM_S:g} s to {what}", timeout=CONFIRM_S)
        return False

    def _show_items(self, title: str, mission: Mission) -> None:
        self.query_one(MissionList).show(title, mission_rows(mission))

    def _request(self) -> PlanRequest:
        return plan_request(
            self.query_one(InputsForm).values(), self.query_one(ParamsForm).values()
        )

    def _need_plan(self) -> jobs.Planned | None:
        if self.planned is None:
            self.error("no plan yet: press p to plan first")
        return self.planned

    # -- actions ---------------------------------------------------------------------------

    def action_zoom(self, factor: float) -> None:
        field_map = self.query_one(FieldMap)
        if factor > 0:
            field_map.zoom_by(factor)
        else:
            field_map.reset_view()

    def action_toggle_side(self) -> None:
        """Hide or show the left panel (the map takes the whole width on small terminals)."""
        self.set_focus(None)
        self.query_one("#side").toggle_class("-hidden")
        self.call_after_refresh(self._redraw_montecarlo)

    def action_toggle_items(self) -> None:
        """Hide or show the mission item list (folded below SMALL_WIDTH columns)."""
        self.query_one("#items").toggle_class("-hidden")
        self.call_after_refresh(self._redraw_montecarlo)

    def action_toggle_log(self) -> None:
        self.query_one("#events").toggle_class("-hidden")

    def action_help(self) -> None:
        self.push_screen(HelpScreen())

    def action_leave_field(self) -> None:
        self.set_focus(None)

    def action_demo(self) -> None:
        if self._start("load"):
            if self._demo_dir is None:
                self._demo_dir = tempfile.TemporaryDirectory(prefix="spray-gcs-demo-")
            self._demo_worker(Path(self._demo_dir.name))

    def _load_from_form(self) -> None:
        try:
            request = self._request()
        except OPERATOR_ERRORS as exc:
            self.error(str(exc))
            return
        if self._start("load"):
            self._load_worker(request)

    def action_plan(self) -> None:
        try:
            request = self._request()
        except OPERATOR_ERRORS as exc:
            self.error(str(exc))
            return
        if self._start("plan"):
            self.notify("planning ...", timeout=2)
            self._plan_worker(request)

    def action_save(self) -> None:
        planned = self._need_plan()
        if planned is None:
            return
        try:
            paths = jobs.save_missions(planned, self.query_one(ActionsPanel).field("mission-path"))
        except OPERATOR_ERRORS as exc:
            self.error(str(exc))
            return
        self.notify("wrote " + ", ".join(str(p) for p in paths))
        self._redraw_montecarlo()  # the replay line's "save it with s first" goes

    def action_validate(self) -> None:
        planned = self._need_plan()
        if planned is None:
            return
        if not validation_available():
            self.error("validation is not available: this build has no simulator")
            return
        try:
            drone, _ = jobs.pick_mission(planned, self.query_one(ActionsPanel).field("drone"))
        except GcsError as exc:
            self.error(str(exc))
            return
        if self._start("validate"):
            self._cancel.clear()
            self.flights, self._tracks, self._fleet = {}, {}, False
            self._show_items(f"drone {drone} (simulator)", planned.result.missions[drone - 1])
            self.query_one(ActionsPanel).result("validation", f"drone {drone}: flying ...")
            self._validate_worker(planned, drone)

    def action_montecarlo(self) -> None:
        """M M: fly the chosen drone's mission N times on the fast path, in the scenario of the
        Monte-Carlo fields (a key pressed twice rather than a button: at 80x24 the fields are
        folded away with the side panel, and the first press says what the runs will be)."""
        planned = self._need_plan()
        if planned is None:
            return
        if not validation_available():
            self.error("validation is not available: this build has no simulator")
            return
        panel = self.query_one(ActionsPanel)
        try:
            drone, mission = jobs.pick_mission(planned, panel.field("drone"))
            mc = monte_carlo_request(panel.field("mc-runs"), panel.field("mc-wind"),
                                     panel.field("mc-from"), panel.field("mc-gusts"))  # fmt: skip
        except GcsError as exc:
            self.error(str(exc))
            return
        if "montecarlo" in self.busy:
            self.notify("monte-carlo is already running (c cancels it)", severity="warning")
            return
        ask = f"fly {mc.runs} Monte-Carlo runs of drone {drone} ({mc.scenario_text()})"
        if not self._confirmed("montecarlo", ask) or not self._start("montecarlo"):
            return
        self._mc_cancel.clear()
        self._mc_plan = planned
        self._mc_job = (drone, mc, time.monotonic(), 0)
        self._show_montecarlo(True)
        if self._mc_timer is not None:
            self._mc_timer.stop()
        self._mc_timer = self.set_interval(1.0, self._mc_tick)
        self._mc_tick()
        panel.result("montecarlo", f"drone {drone}: {mc.runs} runs flying ...")
        path = self._mission_file(planned, drone)
        self._montecarlo_worker(mission, drone, planned.request, path, mc)

    def _mission_file(self, planned: jobs.Planned, drone: int) -> Path:
        """Where s writes drone `drone`'s mission (the replay command names it)."""
        from gcs.mission.planning import mission_paths

        text = self.query_one(ActionsPanel).field("mission-path") or "mission.plan"
        paths = mission_paths(Path(text).expanduser(), len(planned.result.missions))
        return paths[drone - 1]

    def _mc_tick(self) -> None:
        """The panel's progress line (runs done / N, elapsed), every second while it runs."""
        job = self._mc_job
        if job is None or "montecarlo" not in self.busy:
            if self._mc_timer is not None:
                self._mc_timer.stop()
                self._mc_timer = None
            return
        drone, mc, t0, done = job
        self.query_one(MonteCarloPanel).running(
            drone, done, mc.runs, time.monotonic() - t0, mc.scenario_text()
        )

    def _show_montecarlo(self, show: bool) -> None:
        """The Monte-Carlo panel below the map; on a short terminal in place of the sorties."""
        self.query_one(MonteCarloPanel).display = show
        short = self.size.height < BOTH_PANELS_HEIGHT
        self.query_one(PlanSummary).set_class(show and short, "-hidden")

    def action_toggle_montecarlo(self) -> None:
        """o: the Monte-Carlo summary or the sorties (short terminals), or both (tall ones)."""
        if self.montecarlo is None and "montecarlo" not in self.busy:
            self.notify("no Monte-Carlo yet: M M flies one", timeout=3)
            return
        self._show_montecarlo(not self.query_one(MonteCarloPanel).display)
        self._redraw_montecarlo()

    def _vehicle_job(self) -> tuple[jobs.Planned, int, Mission, str, bytes | None] | None:
        """The plan, drone, mission, connection and signing key an upload or a flight needs,
        or None (with one error line) when one of them is missing or wrong."""
        planned = self._need_plan()
        if planned is None:
            return None
        panel = self.query_one(ActionsPanel)
        try:
            drone, mission = jobs.pick_mission(planned, panel.field("drone"))
            url = panel.field("connect")
            if not url:
                raise GcsError("vehicle connection: give one, e.g. udpin:0.0.0.0:14550")
            parse_connection(url)
            key = jobs.signing_key(panel.field("signing-key"))
        except GcsError as exc:
            self.error(str(exc))
            return None
        return planned, drone, mission, url, key

    def action_upload(self) -> None:
        job = self._vehicle_job()
        if job is None:
            return
        planned, drone, mission, url, key = job
        panel = self.query_one(ActionsPanel)
        if self._start("upload"):
            self._cancel.clear()
            self._show_items(f"drone {drone} (upload)", mission)
            panel.result("upload", f"drone {drone}: connecting to {url} ...")
            self._upload_worker(url, mission, key, set_params=panel.flag("set-params"),
                                drone=drone, drones=len(planned.result.missions))  # fmt: skip

    def action_fly(self) -> None:
        """Fly the uploaded mission of the chosen drone and watch it: pressed twice, as the
        other flight keys; gcs fly's pre-flight checks, then arm and start in one go (QGC's
        'slide to start': arming alone would leave a vehicle idling on the ground, which
        ArduCopter disarms again after DISARM_DELAY)."""
        if self._simulating():
            return
        job = self._vehicle_job()
        if job is None or not self._confirmed("fly"):
            return
        planned, drone, mission, url, key = job
        panel = self.query_one(ActionsPanel)
        if self._start("fly"):
            self._cancel.clear()
            self._new_flight(fleet=False)
            self._show_items(f"drone {drone} (flight)", mission)
            panel.result("flight", f"drone {drone}: pre-flight checks on {url} ...")
            origin = planned.result.inputs.terrain.origin
            self._fly_worker(url, mission, origin, key, drone, len(planned.result.missions))

    def _simulating(self) -> bool:
        """A validation or Monte-Carlo runs (one error line): no real flight starts then, one
        flight on the map at a time, and the runs' CPU must not delay a vehicle's telemetry."""
        if "validate" in self.busy:
            self.error("a validation is flying: wait for it, or c cancels it")
        elif "montecarlo" in self.busy:
            self.error("a Monte-Carlo validation is running: wait for it, or c cancels it")
        return bool(self.busy & {"validate", "montecarlo"})

    def action_flight_action(self, action: str) -> None:
        """RTL / pause / continue / land during a flight: the first press asks, a second
        within CONFIRM_S does it (the keys are inactive when no flight is watched)."""
        if "fly" not in self.busy:
            return
        if self._confirmed(action):
            self.flight_control.ask(action)
            self.notify(f"sent: {ACTIONS[action]}")

    def _new_flight(self, *, fleet: bool) -> None:
        self.flights, self._tracks, self._fleet = {}, {}, fleet
        self.flight = None
        self.flight_control = FlightControl()

    def _shown_drone(self, fallback: int) -> int:
        """Whose HUD and item list are on screen: in a fleet flight the drone picked (drone
        field, [ and ]), else the one flight's."""
        if not self._fleet:
            return fallback
        try:
            return int(self.query_one(ActionsPanel).field("drone"))
        except ValueError:
            return fallback

    def on_flight_update(self, message: FlightUpdate) -> None:
        view: FlightView = message.view
        key = view.drone if self._fleet and view.drone is not None else 0
        self.flights[key] = view
        if view.vehicle_xy is not None:
            self._tracks.setdefault(key, []).append(view.vehicle_xy)
        shown_key = self._shown_drone(key)
        shown = self.flights.get(shown_key, view)
        if view.simulated:
            self.sim_flight = view
        elif shown_key == key:
            self.flight = view
        if shown is view:
            panel = self.query_one(FlightPanel)
            panel.show(view.status, simulated=view.simulated, drone=view.drone,
                       others=self._others_line(key))  # fmt: skip
            self.query_one(MissionList).follow(view.status.item, view.reached_items)
        planned = self.planned
        if planned is None:
            return
        route = planned.result.route
        index = {t: k for k, t in enumerate(route.target_ids)}
        sprayed = {t for v in self.flights.values() for t in v.sprayed_ids}
        done = sorted(index[t] for t in sprayed if t in index)
        others = [*shown.others, *((k, v.vehicle_xy) for k, v in self.flights.items()
                                   if k != shown_key and v.vehicle_xy is not None)]  # fmt: skip
        self.query_one(FieldMap).map_layers = dataclasses.replace(
            jobs.plan_layers(planned),
            flown_xy=np.array(self._tracks.get(shown_key, [])).reshape(-1, 2),
            sprayed_xy=route.spray_points_enu[done, :2],
            vehicle_xy=np.array([shown.vehicle_xy] if shown.vehicle_xy else []).reshape(-1, 2),
            other_vehicles=tuple(others),
        )

    def _others_line(self, shown_key: int) -> str:
        """One short line of the other drones of a fleet flight (mode, plants)."""
        return "   ".join(
            f"drone {k} {v.status.mode} {v.status.sprayed}/{v.status.plants_total}"
            for k, v in sorted(self.flights.items()) if k != shown_key and self._fleet
        )  # fmt: skip

    def action_fly_all(self) -> None:
        """Every drone of the plan at once on the one link (drone k = system k), each at its
        staggered start: pressed twice, as f."""
        if self._simulating():
            return
        job = self._vehicle_job()
        if job is None:
            return
        planned, _, _, url, key = job
        missions = planned.result.missions
        if len(missions) < 2:
            self.error("the plan has one drone: f flies it")
            return
        if not self._confirmed("fly_all"):
            return
        if self._start("fly"):
            self._cancel.clear()
            self._new_flight(fleet=True)
            starts = planned.report.get("separation", {}).get("start_delays_s", {})
            delays = [float(starts.get(str(k), 0.0)) * self.start_delay_scale
                      for k in range(1, len(missions) + 1)]  # fmt: skip
            later = ", ".join(f"drone {k} +{d:.0f} s" for k, d in enumerate(delays, 1) if d > 0)
            self.query_one(ActionsPanel).result(
                "flight", f"{len(missions)} drones: pre-flight checks on {url} ..."
                + (f" (staggered: {later})" if later else ""),
            )  # fmt: skip
            origin = planned.result.inputs.terrain.origin
            self._fleet_worker(url, missions, origin, key, delays)

    def action_cancel(self) -> None:
        """Stop a running upload or validation, or stop watching a flight (planning cannot be
        interrupted)."""
        running = self.busy & {"upload", "validate", "fly", "montecarlo"}
        if running:
            self._cancel.set()
            self._mc_cancel.set()
            self.notify(f"cancelling the {' and '.join(sorted(running))} ...")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Enter in an input field: (re)load the inputs, or plan from a parameter field."""
        if (event.input.id or "").startswith("in-"):
            self._load_from_form()
        elif (event.input.id or "").startswith("p-"):
            self.action_plan()
        self.set_focus(None)  # back to the key bindings

    def on_button_pressed(self, event: Button.Pressed) -> None:
        key = (event.button.id or "").removeprefix("b-")
        action = getattr(self, f"action_{key}", None)
        if action is not None:
            action()

    # -- messages up -> attributes down -------------------------------------------------------

    def on_inputs_loaded(self, message: InputsLoaded) -> None:
        self._done("load")
        if message.paths:
            self.query_one(InputsForm).set_values(message.paths)
        self.inputs_loaded = message
        self.planned = None
        self._forget_montecarlo()
        self.query_one(PlanSummary).clear()
        self.query_one(FieldMap).view = View()
        self.query_one(FieldMap).map_layers = jobs.inputs_layers(message.inputs)
        targets = message.inputs.targets  # None only for a field (coverage) request
        what = f"{len(targets)} targets" if targets is not None else "a field"
        self.sub_title = f"{what}, {len(message.inputs.obstacles)} obstacles loaded"

    def on_plan_finished(self, message: PlanFinished) -> None:
        self._done("plan")
        planned = message.planned
        self.planned = planned
        self.query_one(PlanSummary).show(planned.report)
        self.validation = None
        self._forget_montecarlo()
        panel = self.query_one(ActionsPanel)
        panel.result("validation", "not run on this plan")
        panel.result("upload", "not run on this plan")
        self.query_one(FieldMap).map_layers = jobs.plan_layers(planned)
        self._show_items("drone 1 (planned)", planned.result.missions[0])
        self.sub_title = totals_text(planned.report).split(" | ")[0]
        self.notify("plan ready: s saves it, v validates it, u uploads it", timeout=4)

    def on_task_failed(self, message: TaskFailed) -> None:
        self._done(message.task)
        if message.task == "montecarlo":
            self._mc_job = None
            self.query_one(MonteCarloPanel).show([f"Monte-Carlo FAILED: {message.text}"])
        if message.task in ("validate", "upload", "fly", "montecarlo"):
            label = {"validate": "validation", "fly": "flight"}.get(message.task, message.task)
            self.query_one(ActionsPanel).result(label, f"FAILED: {message.text}")
        self.error(message.text)

    def on_task_progress(self, message: TaskProgress) -> None:
        label = f"{message.task}: {message.stage}"
        if message.task == "montecarlo" and self._mc_job is not None:
            drone, mc, t0, _ = self._mc_job
            self._mc_job = (drone, mc, t0, int(message.done))
            self.query_one(MonteCarloPanel).running(
                drone, int(message.done), mc.runs, time.monotonic() - t0, mc.scenario_text()
            )
            label = "monte-carlo: runs"
        self.query_one(ActionsPanel).progress(label, message.done, message.total)

    def on_task_finished(self, message: TaskFinished) -> None:
        self._done(message.task)
        if message.task == "montecarlo":
            self._montecarlo_finished(message.data, message.text)
            return
        label = {"validate": "validation", "fly": "flight"}.get(message.task, "upload")
        self.query_one(ActionsPanel).result(label, message.text)
        if message.task == "validate":
            self.validation = message.data
        failed = message.text.startswith("FAILED")
        self.notify(
            f"{label}: {message.text}", severity="warning" if failed else "information", timeout=8
        )

    def _montecarlo_finished(self, outcome: McOutcome, text: str) -> None:
        self._mc_job = None
        success = outcome.report.get("success", {})
        failed = outcome.cancelled or success.get("passed") != success.get("runs")
        severity: SeverityLevel = "warning" if failed else "information"
        if self._mc_plan is not self.planned:  # p or d while it flew: not this plan's numbers
            self._show_montecarlo(False)
            self.query_one(ActionsPanel).result("montecarlo", "not run on this plan")
            self.notify(f"monte-carlo of the previous plan {text}", severity=severity, timeout=8)
            return
        self.query_one(ActionsPanel).result("montecarlo", text)
        self.show_montecarlo(outcome)
        self.notify(f"monte-carlo {text}", severity=severity, timeout=8)

    def show_montecarlo(self, outcome: McOutcome) -> None:
        """The summary of `outcome` in the panel below the map."""
        self.montecarlo = outcome
        self._show_montecarlo(True)
        self._redraw_montecarlo()

    def _redraw_montecarlo(self) -> None:
        """The summary's lines for the width the panel has now (the side panel and the item
        list take columns from it) and the mission file as it is now (s saves it)."""
        outcome = self.montecarlo
        panel = self.query_one(MonteCarloPanel)
        if outcome is None or "montecarlo" in self.busy or not panel.display:
            return
        width = self.query_one("#main").size.width - 2 or self.size.width - 2  # padding 0 1
        saved = Path(outcome.replay_base[2]).exists()
        panel.show(summary_lines(outcome, mission_saved=saved, width=width))

    def _forget_montecarlo(self) -> None:
        """A new plan or new inputs: the last summary was of another mission."""
        self.montecarlo = None
        if "montecarlo" not in self.busy:
            self._show_montecarlo(False)
            self.query_one(ActionsPanel).result("montecarlo", "not run on this plan")

    def on_log_line(self, message: LogLine) -> None:
        severity: SeverityLevel = "error" if message.level >= logging.ERROR else "warning"
        self.notify(message.text, severity=severity, timeout=6)

    def on_field_map_redrawn(self, message: FieldMap.Redrawn) -> None:
        self.query_one("#legend", Static).update(message.legend)

    def on_data_table_row_highlighted(self, message: DataTable.RowHighlighted) -> None:
        """Picking a sortie in the table picks its drone for Validate and Upload."""
        if message.data_table.id != "sorties":
            return
        row = message.data_table.get_row(message.row_key) if message.row_key else None
        if row:
            self._select_drone(int(row[0]))

    def action_next_drone(self, step: int) -> None:
        """] and [: the next or previous drone of the plan, for upload, fly and the item list."""
        planned = self._need_plan()
        if planned is None:
            return
        count = len(planned.result.missions)
        try:
            drone = int(self.query_one(ActionsPanel).field("drone"))
        except ValueError:
            drone = 1
        self._select_drone((drone - 1 + step) % count + 1)
        self.notify(f"drone {self.query_one(ActionsPanel).field('drone')} of {count} selected",
                    timeout=2)  # fmt: skip

    def _select_drone(self, drone: int) -> None:
        """The drone the next upload, flight and validation are for; its mission in the list."""
        self.query_one(ActionsPanel).set_field("drone", str(drone))
        planned = self.planned
        if planned is None or not 1 <= drone <= len(planned.result.missions):
            return
        flying = self._fleet and "fly" in self.busy
        what = "flight" if flying else "planned"
        self._show_items(f"drone {drone} ({what})", planned.result.missions[drone - 1])
        view = self.flights.get(drone) if flying else None
        if view is not None:  # its last snapshot now, the next ones as they come
            self.post_message(FlightUpdate(view))
