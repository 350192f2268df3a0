"""ActionsPanel: buttons, the mission path, the drone to fly/upload, the connection string,
one progress bar and the result lines of validation and upload."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, Checkbox, Input, Label, ProgressBar, Static
from textual.widgets.button import ButtonVariant

BUTTONS: tuple[tuple[str, str, ButtonVariant], ...] = (
    ("plan", "Plan (p)", "primary"),
    ("demo", "Demo (d)", "default"),
    ("save", "Save (s)", "default"),
    ("validate", "Validate (v)", "default"),
    ("upload", "Upload (u)", "warning"),
)

#: the Monte-Carlo fields: id, label, default (`gcs validate --runs --wind-speed --wind-from
#: --gusts` syntax; the default is a breezy afternoon from the west)
MC_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("mc-runs", "runs", "20"),
    ("mc-wind", "wind m/s", "3-7"),
    ("mc-from", "from deg", "270+-20"),
    ("mc-gusts", "gusts", "light"),
)
LABELS = {"montecarlo": "monte-carlo"}


class ActionsPanel(Vertical):
    """Posts Button.Pressed up (the app handles it); the app sets progress and result lines."""

    def __init__(self, *, mission_path: str, connect: str, id: str | None = None) -> None:
        super().__init__(id=id)
        self._mission_path = mission_path
        self._connect = connect

    def compose(self) -> ComposeResult:
        with Horizontal(id="buttons"):
            for key, label, variant in BUTTONS:
                yield Button(label, id=f"b-{key}", variant=variant)
        yield Label("mission file (.plan, .waypoints)", classes="field-label")
        yield Input(value=self._mission_path, id="mission-path", classes="field")
        with Horizontal(id="link-row"):
            with Vertical(id="drone-box"):
                yield Label("drone", classes="field-label")
                yield Input(value="1", id="drone", classes="field")
            with Vertical(id="connect-box"):
                yield Label("vehicle connection", classes="field-label")
                yield Input(value=self._connect, id="connect", classes="field")
        yield Label("MAVLink 2 signing key (64 hex digits, optional)", classes="field-label")
        yield Input(value="", password=True, id="signing-key", classes="field")
        yield Checkbox(
            "set the parameters the mission needs (MIS_OPTIONS for refill landings)",
            value=False,
            id="set-params",
        )
        yield Label("", id="progress-label")
        yield ProgressBar(total=100, show_eta=False, id="progress")
        yield Static("validation: not run", id="validation-result")
        yield Static("upload: not run", id="upload-result")
        yield Static("flight: not flown", id="flight-result")
        yield Label("Monte-Carlo validation (M M flies the runs)", classes="field-label mc-title")
        with Horizontal(id="mc-row"):
            for key, label, value in MC_FIELDS:
                with Vertical(id=f"{key}-box", classes="mc-box"):
                    yield Label(label, classes="field-label")
                    yield Input(value=value, id=key, classes="field")
        yield Static("monte-carlo: not run", id="montecarlo-result")

    def field(self, key: str) -> str:
        return self.query_one(f"#{key}", Input).value.strip()

    def flag(self, key: str) -> bool:
        return bool(self.query_one(f"#{key}", Checkbox).value)

    def set_field(self, key: str, text: str) -> None:
        self.query_one(f"#{key}", Input).value = text

    def progress(self, label: str, done: float, total: float) -> None:
        self.query_one("#progress-label", Label).update(label)
        self.query_one("#progress", ProgressBar).update(total=max(total, 1), progress=done)

    def result(self, task: str, text: str) -> None:
        label = LABELS.get(task, task)
        self.query_one(f"#{task}-result", Static).update(f"{label}: {text}")
