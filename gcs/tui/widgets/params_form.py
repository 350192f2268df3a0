"""ParamsForm: the planning parameters (numbers as inputs, choices as selects)."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Grid
from textual.widgets import Input, Label, Select

from gcs.tui.params import CHOICES, FIELDS


class ParamsForm(Grid):
    """Two columns of label / field; `values()` returns the texts keyed by PlanRequest field."""

    def compose(self) -> ComposeResult:
        for spec in FIELDS:
            yield Label(spec.label, classes="param-label")
            yield Input(value=spec.default, id=f"p-{spec.key}", classes="param")
        for key, (label, options) in CHOICES.items():
            yield Label(label, classes="param-label")
            yield Select(
                [(o, o) for o in options], value=options[0], allow_blank=False, id=f"p-{key}",
                classes="param",
            )  # fmt: skip

    def values(self) -> dict[str, str]:
        out = {spec.key: self.query_one(f"#p-{spec.key}", Input).value for spec in FIELDS}
        for key in CHOICES:
            out[key] = str(self.query_one(f"#p-{key}", Select).value)
        return out

    def set_value(self, key: str, text: str) -> None:
        """Set one field (tests and the demo use it)."""
        if key in CHOICES:
            self.query_one(f"#p-{key}", Select).value = text
        else:
            self.query_one(f"#p-{key}", Input).value = text
