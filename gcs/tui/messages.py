"""Messages the TUI's workers post up to the app (Textual: attributes down, messages up)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from textual.message import Message

from gcs.mission.planning import PlanInputs

if TYPE_CHECKING:
    from gcs.tui.jobs import Planned


class InputsLoaded(Message):
    """The DEM, targets and obstacles were read (before planning)."""

    def __init__(self, inputs: PlanInputs, paths: dict[str, str] | None = None) -> None:
        super().__init__()
        self.inputs = inputs
        self.paths = paths


class PlanFinished(Message):
    """A plan is ready."""

    def __init__(self, planned: Planned) -> None:
        super().__init__()
        self.planned = planned


class TaskFailed(Message):
    """A worker ended with a typed error: `task` ("plan", "upload" ...), one-line `text`."""

    def __init__(self, task: str, text: str) -> None:
        super().__init__()
        self.task = task
        self.text = text


class TaskProgress(Message):
    """Progress of a long task: `stage` ("upload", "verify", "flight" ...), done of total."""

    def __init__(self, task: str, stage: str, done: float, total: float) -> None:
        super().__init__()
        self.task = task
        self.stage = stage
        self.done = done
        self.total = total


class TaskFinished(Message):
    """A validation or upload ended: a one-line `text` for the operator and its `data`."""

    def __init__(self, task: str, text: str, data: Any = None) -> None:
        super().__init__()
        self.task = task
        self.text = text
        self.data = data


class LogLine(Message):
    """A log record for the screen (see gcs.tui.log_bridge)."""

    def __init__(self, level: int, text: str) -> None:
        super().__init__()
        self.level = level
        self.text = text


class FlightUpdate(Message):
    """A telemetry snapshot of the flight being watched (gcs.tui.fly_job.FlightView)."""

    def __init__(self, view: Any) -> None:
        super().__init__()
        self.view = view
