"""Prescription maps (a GeoTIFF of doses) -> targets: cells above the threshold, or the plants
standing in them; written as real GeoTIFFs with rasterio over the demo vineyard."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from farm_writers import write_dose_tiff
from pyproj import Transformer

from gcs.cli import main
from planner.errors import InputFileError
from planner.prescription import dose_unit_factor, targets_from_prescription
from planner.targets import read_targets
from planner.vineyard import CRS_EPSG, _site_utm

UTM = f"EPSG:{CRS_EPSG}"
CELL_M = 5.0


def _field_map(path: Path, doses: np.ndarray, **kw: object) -> Path:
    """Doses over the vineyard: 11 x 11 cells of 5 m whose centres are the field's 5 m grid
    (plants, on whole metres, never sit on a cell edge)."""
    west0, south0 = _site_utm()
    n = doses.shape[0]
    return write_dose_tiff(path, doses, west=west0 - CELL_M / 2,
                           north=south0 - CELL_M / 2 + n * CELL_M, cell_m=CELL_M, crs=UTM,
                           **kw)  # type: ignore[arg-type]  # fmt: skip


def _pattern() -> np.ndarray:
    rng = np.random.default_rng(3)
    doses = np.round(rng.uniform(0.0, 0.6, size=(11, 11)), 3)
    doses[0, :] = -1.0  # nodata: the northern edge is outside the block
    doses[5, 5] = np.nan  # a hole
    return doses


def test_cells_above_the_threshold_become_targets(tmp_path: Path) -> None:
    doses = _pattern()
    path = _field_map(tmp_path / "rx.tif", doses)
    ts = targets_from_prescription(path, threshold=0.3)
    rows, cols = np.nonzero(np.nan_to_num(doses, nan=-1.0) > 0.3)
    assert len(ts.ids) == len(rows) > 20
    assert ts.ids == tuple(f"C{r}_{c}" for r, c in zip(rows, cols, strict=True))
    assert np.allclose(ts.dose_l, doses[rows, cols], atol=1e-6)
    west0, south0 = _site_utm()
    x, y = Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(ts.lon_deg, ts.lat_deg)
    assert np.allclose(x, west0 + CELL_M * cols, atol=1e-4)  # cell centres
    assert np.allclose(y, south0 + CELL_M * (10 - rows), atol=1e-4)
    every = targets_from_prescription(path)  # default threshold 0: every dosed cell
    assert len(every.ids) == int((np.nan_to_num(doses, nan=-1.0) > 0).sum())
    assert not any(i.startswith("C0_") or i == "C5_5" for i in every.ids)  # nodata, NaN


def test_units_per_area_and_millilitres(tmp_path: Path) -> None:
    doses = np.full((11, 11), 200.0)
    per_ha = targets_from_prescription(_field_map(tmp_path / "a.tif", doses, units="L/ha"),
                                       threshold=100.0)  # fmt: skip
    assert np.allclose(per_ha.dose_l, 200.0 * CELL_M**2 / 1e4)  # 0.5 L on each 25 m2 cell
    ml = targets_from_prescription(_field_map(tmp_path / "b.tif", doses, units="mL/plant"))
    assert np.allclose(ml.dose_l, 0.2)
    assert dose_unit_factor("kg/ha", 1.0) is None
    with pytest.raises(InputFileError, match="band unit 'kg/ha' is not a dose"):
        targets_from_prescription(_field_map(tmp_path / "c.tif", doses, units="kg/ha"))


def test_plants_take_the_dose_of_their_cell(vineyard, tmp_path: Path) -> None:
    plants = read_targets(vineyard.targets)
    doses = _pattern()
    path = _field_map(tmp_path / "rx.tif", doses)
    ts = targets_from_prescription(path, threshold=0.3, plants=plants)
    west0, south0 = _site_utm()
    x, y = Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(
        plants.lon_deg, plants.lat_deg
    )
    col = np.floor((np.asarray(x) - (west0 - 2.5)) / CELL_M).astype(int)
    row = np.floor((south0 + 52.5 - np.asarray(y)) / CELL_M).astype(int)
    cell = np.nan_to_num(doses[row, col], nan=-1.0)
    keep = np.nonzero(cell > 0.3)[0]
    assert 0 < len(keep) < len(plants.ids)
    assert ts.ids == tuple(plants.ids[i] for i in keep)
    assert np.allclose(ts.dose_l, cell[keep], atol=1e-6)
    # per area: the plants of a cell share its litres
    shared = targets_from_prescription(
        _field_map(tmp_path / "ha.tif", np.full((11, 11), 400.0), units="L/ha"), plants=plants
    )
    _, inverse, counts = np.unique(row * 11 + col, return_inverse=True, return_counts=True)
    assert np.allclose(shared.dose_l, 400.0 * CELL_M**2 / 1e4 / counts[inverse])
    assert shared.dose_l.sum() == pytest.approx(1.0 * len(counts))


def test_gcs_plan_from_a_prescription_map(vineyard, tmp_path: Path) -> None:
    doses = _pattern()
    rx = _field_map(tmp_path / "rx.tif", doses)
    report = tmp_path / "plan.json"
    argv = ["plan", "--dem", str(vineyard.dem), "--home", vineyard.home_arg,
            "--prescription", str(rx), "--threshold", "0.45", "-o", str(tmp_path / "m.plan"),
            "--report", str(report), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    data = json.loads(report.read_text())
    above = np.nan_to_num(doses, nan=-1.0) > 0.45
    assert data["targets"] == int(above.sum())
    assert data["litres"] == pytest.approx(float(doses[above].sum()), abs=1e-3)
    plants_report = tmp_path / "plants.json"
    argv = [*argv[:-3], "--report", str(plants_report), "--plants", str(vineyard.targets),
            "--threshold", "0.3", "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    expected = targets_from_prescription(rx, threshold=0.3, plants=read_targets(vineyard.targets))
    planned = json.loads(plants_report.read_text())
    assert sorted(t for s in planned["sorties"] for t in s["targets"]) == sorted(expected.ids)
    assert planned["litres"] == pytest.approx(float(expected.dose_l.sum()), abs=1e-3)


def test_the_cell_budget_is_checked_before_reading(tmp_path: Path, monkeypatch) -> None:
    import planner.prescription as rx

    path = _field_map(tmp_path / "rx.tif", _pattern())
    monkeypatch.setattr(rx, "MAX_READ_CELLS", 100)
    with pytest.raises(InputFileError, match=r"11 x 11 cells .* crop it to the field"):
        targets_from_prescription(path)
    monkeypatch.setattr(rx, "MAX_TARGETS", 10)
    monkeypatch.setattr(rx, "MAX_READ_CELLS", 10_000)
    with pytest.raises(InputFileError, match="more than 10 cells are above the threshold"):
        targets_from_prescription(path)
