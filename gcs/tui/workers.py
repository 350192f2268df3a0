"""WorkerApp: the blocking jobs of the TUI (reading files, planning, validation, pymavlink),
each run in a thread worker that reports with exactly one message (Textual: messages up)."""

from __future__ import annotations

import logging
import threading
from pathlib import Path

from textual import work
from textual.app import App

from gcs.errors import GcsError
from gcs.mission.items import Mission
from gcs.mission.planning import PlanRequest
from gcs.tui import jobs
from gcs.tui.fly_job import FlightControl
from gcs.tui.messages import (
    FlightUpdate,
    InputsLoaded,
    PlanFinished,
    TaskFailed,
    TaskFinished,
    TaskProgress,
)
from gcs.tui.montecarlo_job import McRequest, headline
from gcs.tui.params import plan_request
from gcs.tui.validation import validate_text
from planner.errors import PlanningError
from planner.geo import GeoOrigin

log = logging.getLogger(__name__)


def _post(app: App[int], message: FlightUpdate) -> None:
    app.post_message(message)


OPERATOR_ERRORS = (PlanningError, GcsError, OSError)


class WorkerApp(App[int]):
    """The threads behind the app's actions; the subclass handles the messages they post."""

    def __init__(self) -> None:
        super().__init__()
        self._cancel = threading.Event()
        self._mc_cancel = threading.Event()  # the Monte-Carlo's (c sets both)
        self.upload_timeout_s = 10.0
        self.sim_model = "auto"  # flight model of the validation SITL (tests use "kinematic")
        self.sim_speedup = 200.0  # simulated seconds per wall-clock second in validation
        #: the plan's staggered starts are flight seconds; against a SITL running X times real
        #: time the wall-clock wait is 1/X of them (tests), against vehicles 1
        self.start_delay_scale = 1.0
        self.flight_control = FlightControl()  # the operator's actions for the flying thread

    def _fail(self, task: str, exc: Exception) -> None:
        if not isinstance(exc, OPERATOR_ERRORS):
            log.info("%s failed", task, exc_info=exc)  # the traceback stays in the log
            text = f"{task} failed unexpectedly: {type(exc).__name__}: {exc}"
        else:
            text = str(exc)
        self.post_message(TaskFailed(task, text))

    @work(thread=True, group="load")
    def _demo_worker(self, out_dir: Path) -> None:
        try:
            paths = jobs.write_demo(out_dir)
            request = plan_request(paths, {})
            self.post_message(InputsLoaded(jobs.read_inputs(request), paths=paths))
        except Exception as exc:
            self._fail("load", exc)

    @work(thread=True, group="load")
    def _load_worker(self, request: PlanRequest) -> None:
        try:
            self.post_message(InputsLoaded(jobs.read_inputs(request)))
        except Exception as exc:
            self._fail("load", exc)

    @work(thread=True, group="plan")
    def _plan_worker(self, request: PlanRequest) -> None:
        def progress(stage: str, done: int, total: int) -> None:
            self.post_message(TaskProgress("plan", stage, done, total))

        try:
            self.post_message(PlanFinished(jobs.make_plan(request, progress)))
        except Exception as exc:
            self._fail("plan", exc)

    @work(thread=True, group="validate")
    def _validate_worker(self, planned: jobs.Planned, drone: int) -> None:
        def progress(stage: str, done: float, total: float) -> None:
            self.post_message(TaskProgress("validate", stage, done, total))

        try:
            text, data = validate_text(
                planned,
                drone,
                progress,
                model=self.sim_model,
                speedup=self.sim_speedup,
                cancel=self._cancel,
                on_view=lambda v: _post(self, FlightUpdate(v)),
            )
            self.post_message(TaskFinished("validate", text, data))
        except Exception as exc:
            self._fail("validate", exc)

    @work(thread=True, group="montecarlo")
    def _montecarlo_worker(
        self, mission: Mission, drone: int, request: PlanRequest, mission_path: Path,
        mc: McRequest,
    ) -> None:  # fmt: skip
        from gcs.tui.montecarlo_job import run_monte_carlo

        def progress(done: int, total: int) -> None:
            self.post_message(TaskProgress("montecarlo", "runs", done, total))

        try:
            outcome = run_monte_carlo(
                mission, drone=drone, dem=request.dem, obstacles=request.obstacles,
                mission_path=mission_path, request=mc, cancel=self._mc_cancel, progress=progress,
            )  # fmt: skip
            self.post_message(TaskFinished("montecarlo", headline(outcome), outcome))
        except Exception as exc:
            self._fail("montecarlo", exc)

    @work(thread=True, group="fly")
    def _fly_worker(
        self, url: str, mission: Mission, origin: GeoOrigin, key: bytes | None,
        drone: int = 1, drones: int = 1,
    ) -> None:  # fmt: skip
        from gcs.tui.fly_job import fly_mission, outcome_text

        try:
            outcome = fly_mission(
                url, mission, origin, on_view=lambda v: _post(self, FlightUpdate(v)),
                control=self.flight_control, cancel=self._cancel, signing_key=key,
                timeout_s=self.upload_timeout_s, drone=drone, drones=drones,
            )  # fmt: skip
            self.post_message(TaskFinished("fly", outcome_text(outcome), outcome))
        except Exception as exc:
            self._fail("fly", exc)

    @work(thread=True, group="fly")
    def _fleet_worker(
        self, url: str, missions: tuple[Mission, ...], origin: GeoOrigin, key: bytes | None,
        delays_s: list[float],
    ) -> None:  # fmt: skip
        from gcs.tui.fleet_job import fleet_text, fly_fleet

        try:
            outcomes = fly_fleet(
                url, missions, origin, delays_s=delays_s,
                on_view=lambda v: _post(self, FlightUpdate(v)), control=self.flight_control,
                cancel=self._cancel, signing_key=key, timeout_s=self.upload_timeout_s,
            )  # fmt: skip
            self.post_message(TaskFinished("fly", fleet_text(outcomes), outcomes))
        except Exception as exc:
            self._fail("fly", exc)

    @work(thread=True, group="upload")
    def _upload_worker(
        self, url: str, mission: Mission, key: bytes | None, *, set_params: bool = False,
        drone: int = 1,
        drones: int = 1,
    ) -> None:  # fmt: skip
        def progress(stage: str, done: int, total: int) -> None:
            self.post_message(TaskProgress("upload", stage, done, total))

        try:
            self.post_message(
                TaskFinished(
                    "upload",
                    jobs.upload_text(
                        url,
                        mission,
                        progress,
                        self._cancel,
                        self.upload_timeout_s,
                        key,
                        set_params=set_params,
                        drone=drone,
                        drones=drones,
                    ),
                )
            )
        except Exception as exc:
            self._fail("upload", exc)
