"""HelpScreen: what every key does and the order of a flying day's work (`?` opens it)."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

KEYS: tuple[tuple[str, str], ...] = (
    ("p", "plan the route with the inputs and parameters on the left"),
    ("s", "save the mission(s) to the mission file (one .plan per drone)"),
    ("v", "validate: fly the mission in the simulator over MAVLink"),
    ("M M", "Monte-Carlo: fly the runs of the Monte-Carlo fields on the fast path (below)"),
    ("o", "show or hide the Monte-Carlo summary (in place of the sorties when short)"),
    ("u", "upload the mission to the vehicle at 'vehicle connection' and verify it"),
    ("f f", "fly: pre-flight checks, then arm and start the uploaded mission (see below)"),
    ("F F", "fly every drone of the plan at once on the one link, at their staggered starts"),
    ("r r", "in flight: return to launch (RTL)"),
    ("b b", "in flight: pause (BRAKE; LOITER when BRAKE is refused)"),
    ("g g", "in flight: go on with the mission (AUTO resumes at the current item)"),
    ("n n", "in flight: land where the vehicle is (LAND)"),
    ("c", "cancel what is running (uploads, validations); in flight: stop watching"),
    ("d", "load the demo vineyard"),
    ("m", "hide or show the left panel (the map takes the whole width)"),
    ("i", "hide or show the mission item list (current item ▶, reached ✓)"),
    ("[ / ]", "previous / next drone of the plan (drone k: system k when a link has several)"),
    ("l", "hide or show the event log"),
    ("+ / - / 0", "zoom the map in, out, whole field"),
    ("esc", "leave the field being edited"),
    ("?", "this help"),
    ("q", "quit"),
)

WORKFLOW = (
    "A flying day: load the DEM, the plants and the obstacles; p to plan; read the sorties "
    "table (time, litres, Wh per trip); v to fly it in the simulator; s to save; connect the "
    "vehicle and u to upload (tick 'set the parameters' for refill landings). Every error and "
    "event stays in the log below the map."
)

FLYING = (
    "Flight keys act on the second press within 3 s (the first one asks). They work only "
    "while a flight is watched; planning, demo and upload keys only on the ground. f arms and "
    "starts in one confirmed gesture, as QGroundControl's 'slide to start': a vehicle armed "
    "and left on the ground is disarmed again by ArduCopter after DISARM_DELAY, so a separate "
    "arm key would only add a step. The validation flight (v) is drawn live on the map and in "
    "the panel the same way, from the simulator's telemetry."
)


MONTE_CARLO = (
    "Monte-Carlo (M M): the chosen drone's mission flown 'runs' times by the compiled model in "
    "this process, each run seeded (seeds 0..N-1) with a wind drawn from the fields (m/s "
    "LO-HI, from DEG+-SPREAD, gusts none/light/moderate/severe: gcs validate's syntax). A key "
    "pressed twice rather than a button: at 80x24 the fields fold away with the side panel (m "
    "shows them), and the first press says what will fly. The panel below the map counts the "
    "runs, c stops them (the runs done are summarised), then shows the success probability "
    "with its Wilson 95 % interval, overall and per limit, the worst seeds (margin: how close "
    "to the tightest limit, below 0 broken) and the command that replays the worst one."
)

class HelpScreen(ModalScreen[None]):
    """A modal list of the keys; any of escape, ? or q closes it."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape,question_mark,q", "close", "close"),
    ]

    DEFAULT_CSS = """
    HelpScreen {
        align: center middle;
    }
    HelpScreen > VerticalScroll {
        width: 76;
        max-width: 100%;
        height: auto;
        max-height: 100%;
        border: thick $accent;
        background: $panel;
        padding: 0 1;
    }
    """

    def compose(self) -> ComposeResult:
        lines = [f"[b]{key:>9}[/b]  {what}" for key, what in KEYS]
        with VerticalScroll():
            yield Static("[b]spray-gcs keys[/b]", id="help-title")
            yield Static("\n".join(lines), id="help-keys")
            yield Static(WORKFLOW, id="help-workflow")
            yield Static(FLYING, id="help-flying")
            yield Static(MONTE_CARLO, id="help-montecarlo")

    def action_close(self) -> None:
        self.dismiss()
