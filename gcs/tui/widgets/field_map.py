"""FieldMap: the top-down map of the field (terrain shading, obstacles, routes, targets, home).

Attributes down: the app sets `map_layers` (a MapLayers, or None for an empty map); the widget
rasterises it for its current size, redraws on every resize and posts `FieldMap.Redrawn` up
(the app updates the legend from it).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import ClassVar

import numpy as np
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual.binding import Binding, BindingType
from textual.events import Click, Resize
from textual.message import Message
from textual.reactive import reactive
from textual.strip import Strip
from textual.widget import Widget

from gcs.tui.map_raster import (
    DRONE_BASE,
    FG_HOME,
    FG_OBSTACLE,
    FG_TARGET,
    HOME_GLYPH,
    OBSTACLE_GLYPH,
    REFILL_GLYPH,
    ROUTE_GLYPH,
    SPRAYED_GLYPH,
    TARGET_GLYPH,
    VEHICLE_GLYPH,
    MapLayers,
    MapRaster,
    View,
    rasterize,
)

DRONE_COLOURS = ("#00e5ff", "#ff4dff", "#ffe600", "#4d7cff", "#ff9a1f", "#ffffff")
_FG = {FG_TARGET: ("#ff2d2d", True), FG_HOME: ("#ffffff", True), FG_OBSTACLE: ("#0c2e0c", False)}
_FG.update({DRONE_BASE + k: (c, True) for k, c in enumerate(DRONE_COLOURS)})


def legend(raster: MapRaster, layers: MapLayers) -> Text:
    """One line: what each glyph means, the drones' colours and the scale."""
    text = Text()
    items = [(TARGET_GLYPH, _FG[FG_TARGET][0], "target"), (HOME_GLYPH, _FG[FG_HOME][0], "home")]
    if len(layers.depots_xy) > 1:
        items.append((REFILL_GLYPH, _FG[FG_HOME][0], "refill"))
    if layers.obstacles.items:
        items.append((OBSTACLE_GLYPH, "#5a8f5a", "obstacle"))
    if len(layers.sprayed_xy):
        items.append((SPRAYED_GLYPH, _FG[FG_TARGET][0], "sprayed"))
    if len(layers.vehicle_xy):
        items.append((VEHICLE_GLYPH, _FG[FG_HOME][0], "vehicle"))
    if layers.other_vehicles:  # in their drone's colour, as the drone's route
        items.append((VEHICLE_GLYPH, DRONE_COLOURS[0], "other drones"))
    for drone in sorted({d for d, _ in layers.tracks}):
        colour = DRONE_COLOURS[(drone - 1) % len(DRONE_COLOURS)]
        items.append((ROUTE_GLYPH, colour, f"drone {drone}"))
    for glyph, colour, name in items:
        text.append(f" {glyph} ", style=f"bold {colour}")
        text.append(name)
    proj = raster.projection
    text.append(f"   north up, {proj.col_m:.2f} m/column")
    text.append("   +/-/0 zoom, click centres, arrows pan", style="dim")
    return text


def strips_of(raster: MapRaster, style_of: Callable[[int], Style]) -> list[Strip]:
    """One Strip per row, one Segment per run of cells with the same glyph colour and ground
    colour (the shading is quantised to 32 levels a channel so that runs are long)."""
    rgb = (raster.bg_rgb // 8 * 8).astype(np.int64)
    keys = (raster.fg.astype(np.int64) + 1) << 24 | rgb[..., 0] << 16 | rgb[..., 1] << 8
    keys |= rgb[..., 2]
    width = keys.shape[1]
    strips = []
    for glyphs, row in zip(raster.glyph, keys, strict=True):
        text = "".join(glyphs.tolist())
        cuts = [0, *(np.flatnonzero(row[1:] != row[:-1]) + 1).tolist(), width]
        segments = [Segment(text[a:b], style_of(int(row[a]))) for a, b in itertools.pairwise(cuts)]
        strips.append(Strip(segments, width))
    return strips


class FieldMap(Widget):
    """The field from above, north up; empty until the app gives it layers."""

    class Redrawn(Message):
        """The map was rasterised again (new layers or a new size)."""

        def __init__(self, field_map: FieldMap, legend: Text) -> None:
            super().__init__()
            self.field_map = field_map
            self.legend = legend

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("left", "pan(-1, 0)", "pan", show=False),
        Binding("right", "pan(1, 0)", "pan", show=False),
        Binding("up", "pan(0, 1)", "pan", show=False),
        Binding("down", "pan(0, -1)", "pan", show=False),
    ]
    can_focus = True
    # Not `layers`: that name is Textual's Widget.layers (the CSS layer names the compositor reads).
    map_layers: reactive[MapLayers | None] = reactive(None, layout=False)
    view: reactive[View] = reactive(View, layout=False)

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.raster: MapRaster | None = None
        self._strips: list[Strip] = []
        self._styles: dict[int, Style] = {}  # packed cell key (see _style) -> style

    def watch_map_layers(self) -> None:
        self._rebuild()

    def watch_view(self) -> None:
        self._rebuild()

    def zoom_by(self, factor: float) -> None:
        """Zoom in (factor > 1) or out about the current centre; 1x is the whole field."""
        zoom = min(max(self.view.zoom * factor, 1.0), 64.0)
        centre = self._centre() if zoom > 1.0 else None
        self.view = View(zoom=zoom, centre_xy=centre)

    def reset_view(self) -> None:
        self.view = View()

    def action_pan(self, right: int, up: int) -> None:
        """Move the view by a quarter of the map's width/height."""
        if self.raster is None:
            return
        proj = self.raster.projection
        x, y = self._centre()
        step_x, step_y = proj.cols * proj.col_m / 4.0, proj.rows * proj.row_m / 4.0
        self.view = View(zoom=self.view.zoom, centre_xy=(x + right * step_x, y + up * step_y))

    def on_click(self, event: Click) -> None:
        """A click centres the map on the clicked point."""
        if self.raster is None:
            return
        xs, ys = self.raster.projection.centres()
        col = min(max(event.x, 0), len(xs) - 1)
        row = min(max(event.y, 0), len(ys) - 1)
        self.view = View(zoom=self.view.zoom, centre_xy=(float(xs[col]), float(ys[row])))

    def _centre(self) -> tuple[float, float]:
        if self.raster is None:
            return self.view.centre_xy or (0.0, 0.0)
        proj = self.raster.projection
        return (
            proj.x0_m + proj.cols * proj.col_m / 2.0,
            proj.y_top_m - proj.rows * proj.row_m / 2.0,
        )

    def on_resize(self, event: Resize) -> None:
        self._rebuild()

    def _style(self, key: int) -> Style:
        """The style of a packed cell key: fg palette index << 24 | r << 16 | g << 8 | b."""
        style = self._styles.get(key)
        if style is None:
            fg, rgb = (key >> 24) - 1, key & 0xFFFFFF
            colour, bold = _FG.get(fg, (None, False))
            style = Style(color=colour, bgcolor=f"#{rgb:06x}", bold=bold)
            self._styles[key] = style
        return style

    def _rebuild(self) -> None:
        width, height = self.size.width, self.size.height
        layers = self.map_layers
        if layers is None or width < 1 or height < 1:
            self.raster, self._strips = None, []
            self.refresh()
            return
        raster = rasterize(layers, width, height, self.view)
        self.raster, self._strips = raster, strips_of(raster, self._style)
        self.refresh()
        self.post_message(self.Redrawn(self, legend(raster, layers)))

    def render_line(self, y: int) -> Strip:
        if y < len(self._strips):
            return self._strips[y]
        return Strip.blank(self.size.width, self.rich_style)
