"""FieldMap's strips: one per row, the raster's glyphs in order, ground colour as background."""

from __future__ import annotations

import numpy as np
from rich.style import Style

from gcs.tui.map_raster import FG_NONE, FG_TARGET, TARGET_GLYPH, MapRaster, Projection
from gcs.tui.widgets.field_map import DRONE_COLOURS, FieldMap, strips_of


def _raster(rows: int, cols: int) -> MapRaster:
    rng = np.random.default_rng(5)
    glyph = np.full((rows, cols), " ", dtype="<U1")
    fg = np.full((rows, cols), FG_NONE, dtype=np.int8)
    glyph[1, 2], fg[1, 2] = TARGET_GLYPH, FG_TARGET
    glyph[2, 3:6], fg[2, 3:6] = "•", 3
    bg = np.repeat(rng.integers(0, 256, size=(rows, 1, 3)), cols, axis=1).astype(np.uint8)
    bg[:, cols // 2 :] = 200
    proj = Projection(x0_m=0.0, y_top_m=0.0, col_m=1.0, row_m=2.0, cols=cols, rows=rows)
    return MapRaster(glyph=glyph, fg=fg, bg_rgb=bg, projection=proj)


def test_strips_hold_the_glyphs_and_colours() -> None:
    raster = _raster(4, 12)
    seen: dict[int, Style] = {}

    def style_of(key: int) -> Style:
        fg, rgb = (key >> 24) - 1, key & 0xFFFFFF
        seen[key] = Style(color=None if fg < 0 else "red", bgcolor=f"#{rgb:06x}")
        return seen[key]

    strips = strips_of(raster, style_of)
    assert len(strips) == 4 and all(s.cell_length == 12 for s in strips)
    for j, strip in enumerate(strips):
        assert "".join(seg.text for seg in strip) == "".join(raster.glyph[j].tolist())
    # row 2: plain ground, a run of three route cells, then the other ground colour
    runs = [(seg.text, seg.style) for seg in strips[2]]
    assert [t for t, _ in runs] == ["   ", "•••", "      "]
    assert runs[1][1] is not None and runs[1][1].color is not None
    assert runs[-1][1] is not None and runs[-1][1].bgcolor is not None
    assert runs[-1][1].bgcolor.name == "#c8c8c8"  # 200 quantised to a multiple of 8
    assert len(DRONE_COLOURS) >= 6


def test_map_layers_do_not_shadow_textual_layers() -> None:
    """The map's data lives in `map_layers`; `layers` stays Textual's tuple of CSS layer names
    (the compositor iterates it when the widget holds children)."""
    field_map = FieldMap()
    assert field_map.map_layers is None
    assert field_map.layers == ("default",)
