"""InputsForm: the three input paths (DEM, targets, obstacles) and the home point."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Input, Label

PATH_FIELDS = (
    ("dem", "DEM GeoTIFF"),
    ("targets", "targets (CSV / GeoJSON)"),
    ("obstacles", "obstacles GeoJSON (optional)"),
    ("home", "home LAT,LON (blank: south of targets)"),
)


class InputsForm(Vertical):
    """Input files; `values()` reads them, `set_values()` fills them (the demo does)."""

    def __init__(self, values: dict[str, str] | None = None, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._initial = values or {}

    def compose(self) -> ComposeResult:
        for key, label in PATH_FIELDS:
            yield Label(label, classes="field-label")
            yield Input(value=self._initial.get(key, ""), id=f"in-{key}", classes="field")

    def values(self) -> dict[str, str]:
        return {key: self.query_one(f"#in-{key}", Input).value for key, _ in PATH_FIELDS}

    def set_values(self, values: dict[str, str]) -> None:
        for key, text in values.items():
            self.query_one(f"#in-{key}", Input).value = text
