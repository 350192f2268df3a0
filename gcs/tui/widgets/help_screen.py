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
    ("u", "upload the mission to the vehicle at 'vehicle connection' and verify it"),
    ("c", "cancel what is running (planning waits, uploads, validation)"),
    ("d", "load the demo vineyard"),
    ("m", "hide or show the left panel (the map takes the whole width)"),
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
        lines = [f"[b]{key:>10}[/b]  {what}" for key, what in KEYS]
        with VerticalScroll():
            yield Static("[b]spray-gcs keys[/b]", id="help-title")
            yield Static("\n".join(lines), id="help-keys")
            yield Static(WORKFLOW, id="help-workflow")

    def action_close(self) -> None:
        self.dismiss()
