"""Mission files: QGroundControl .plan (JSON) and "QGC WPL 110" waypoint files.

.plan: fileType "Plan", version 1; mission version 2 with plannedHomePosition, firmwareType
(3 ArduPilot, 12 PX4, 0 generic), vehicleType, cruiseSpeed/hoverSpeed and SimpleItems whose
`params` hold param1..4, lat, lon, alt (`null` for NaN). Also read: the legacy item form
(`coordinate` [lat, lon, alt] + `params[4]`) and ComplexItems (survey, corridor scan) through
their inner simple items. geoFence (version 2: circles, polygons) and rallyPoints (version 2:
points) are read into / written from `Mission.fence` / `Mission.rally` as wire items.

WPL: a "QGC WPL 110" header, then one tab-separated row of 12 columns per item
(index, current, frame, command, param1..4, lat, lon, alt, autocontinue); row 0 is home.

Every write is atomic: a temporary file in the destination folder, then `os.replace`.
Every malformed input raises `MissionFileError(path, problem)`.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gcs.errors import GcsError, MissionError, MissionFileError
from gcs.mission.items import MavCmd, MavFrame, Mission, MissionItem, SprayTarget, spray_on_indices
from planner.atomic import write_text_atomic
from planner.errors import OutputFileError
from planner.json_text import JsonTextError, parse_json

__all__ = [
    "mission_text",
    "plan_to_json",
    "read_mission",
    "read_plan",
    "read_plan_text",
    "read_wpl",
    "read_wpl_text",
    "wpl_to_text",
    "write_atomic",
    "write_mission",
    "write_plan",
    "write_wpl",
]

log = logging.getLogger(__name__)

FIRMWARE_TYPES = {"generic": 0, "ardupilot": 3, "px4": 12}
_FIRMWARE_BY_TYPE = {v: k for k, v in FIRMWARE_TYPES.items()}
# QGC AltitudeMode per frame: 1 relative, 2 AMSL, 4 terrain frame (3 = AMSL computed by QGC).
_ALTITUDE_MODE = {
    MavFrame.GLOBAL_RELATIVE_ALT: 1,
    MavFrame.GLOBAL_RELATIVE_ALT_INT: 1,
    MavFrame.GLOBAL: 2,
    MavFrame.GLOBAL_INT: 2,
    MavFrame.GLOBAL_TERRAIN_ALT: 4,
    MavFrame.GLOBAL_TERRAIN_ALT_INT: 4,
}
WPL_HEADER = "QGC WPL 110"


# ---------------------------------------------------------------------------------------------
# atomic writes and reading


def write_atomic(path: str | os.PathLike[str], text: str, *, newline: str = "\n") -> Path:
    """Write `text` to `path` atomically (planner.atomic); errors name the file."""
    try:
        return write_text_atomic(path, text, newline=newline)
    except OutputFileError as exc:
        raise MissionFileError(exc.path, exc.problem) from exc


def _read_text(path: str | os.PathLike[str]) -> str:
    target = Path(path)
    try:
        data = target.read_bytes()
    except FileNotFoundError:
        raise MissionFileError(target, "no such file") from None
    except IsADirectoryError:
        raise MissionFileError(target, "is a folder, not a mission file") from None
    except OSError as exc:
        raise MissionFileError(target, f"cannot read the file: {exc.strerror}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MissionFileError(target, f"not a text file (byte {exc.start} is not UTF-8)") from None


# ---------------------------------------------------------------------------------------------
# value helpers


def _num(value: Any, what: str, path: Path) -> float:
    """A JSON number (or null -> NaN)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(path, f"{what} is not a number: {_short(value)}")
    try:
        return float(value)
    except OverflowError:
        raise MissionFileError(path, f"{what} is far too large: {_short(value)}") from None


def _short(value: Any) -> str:
    """repr of a value from a file, cut so that an error stays one readable line."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


def _int(value: Any, what: str, path: Path) -> int:
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if (
        isinstance(value, bool)
        or not isinstance(value, float)
        or not math.isfinite(value)
        or value != int(value)
    ):
        raise MissionFileError(path, f"{what} is not an integer: {_short(value)}")
    return int(value)


def _json_num(value: float) -> float | int | None:
    """NaN -> null; integral floats kept as float (exact round trip through json)."""
    if math.isnan(value):
        return None
    return value


# ---------------------------------------------------------------------------------------------
# .plan reading


def _simple_item(raw: Any, where: str, path: Path) -> MissionItem:
    if not isinstance(raw, dict):
        raise MissionFileError(path, f"{where} is not a JSON object")
    if "command" not in raw:
        raise MissionFileError(path, f"{where} has no 'command'")
    command = _int(raw["command"], f"{where} command", path)
    if "frame" not in raw:
        raise MissionFileError(path, f"{where} (command {command}) has no 'frame'")
    frame = _int(raw["frame"], f"{where} frame", path)
    params = raw.get("params")
    if not isinstance(params, list):
        raise MissionFileError(path, f"{where} (command {command}) has no 'params' list")
    if "coordinate" in raw:  # legacy form: params[4] + coordinate [lat, lon, alt]
        coordinate = raw["coordinate"]
        if not isinstance(coordinate, list) or len(coordinate) != 3:
            raise MissionFileError(path, f"{where} 'coordinate' is not [lat, lon, alt]")
        if len(params) != 4:
            raise MissionFileError(path, f"{where} legacy 'params' must hold 4 values")
        values = [*params, *coordinate]
    else:
        if len(params) != 7:
            raise MissionFileError(
                path, f"{where} 'params' must hold 7 values, it has {len(params)}"
            )
        values = params
    p1, p2, p3, p4, lat, lon, alt = (
        _num(v, f"{where} params[{i}]", path) for i, v in enumerate(values)
    )
    auto = raw.get("autoContinue", True)
    if not isinstance(auto, bool):
        raise MissionFileError(path, f"{where} 'autoContinue' is not true/false")
    if frame == MavFrame.GLOBAL and raw.get("AltitudeMode") == 3 and math.isnan(alt):
        log.warning("%s: %s is above terrain but its AMSL altitude was never computed", path, where)
    try:
        return MissionItem(
            command=command,
            frame=frame,
            param1=p1,
            param2=p2,
            param3=p3,
            param4=p4,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            autocontinue=auto,
        )
    except MissionError as exc:
        raise MissionFileError(path, f"{where}: {exc}") from None


def _complex_items(raw: dict[str, Any], where: str, path: Path) -> list[MissionItem]:
    kind = raw.get("complexItemType", "?")
    inner = raw.get("TransectStyleComplexItem")
    container = inner if isinstance(inner, dict) else raw
    items = container.get("Items")
    if not isinstance(items, list):
        raise MissionFileError(
            path,
            f"{where} (complex item {kind!r}) stores no 'Items': QGC builds them itself and"
            " this tool cannot; save the mission from QGC as plain items or WPL",
        )
    return [_simple_item(it, f"{where} ({kind}) item {j + 1}", path) for j, it in enumerate(items)]


def _fence_items(raw: Any, path: Path) -> tuple[MissionItem, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, dict):
        raise MissionFileError(path, "'geoFence' is not a JSON object")
    items: list[MissionItem] = []
    polygons = raw.get("polygons", [])
    legacy = raw.get("polygon")  # geoFence version 1: one inclusion polygon of [lat, lon]
    if isinstance(legacy, list) and legacy and isinstance(polygons, list):
        polygons = [{"inclusion": True, "polygon": legacy}, *polygons]
    circles = raw.get("circles", [])
    if not isinstance(polygons, list) or not isinstance(circles, list):
        raise MissionFileError(path, "geoFence 'polygons'/'circles' are not lists")
    for k, poly in enumerate(polygons):
        if not isinstance(poly, dict) or not isinstance(poly.get("polygon"), list):
            raise MissionFileError(path, f"geoFence polygon {k + 1} has no 'polygon' list")
        vertices = poly["polygon"]
        if len(vertices) < 3:
            raise MissionFileError(path, f"geoFence polygon {k + 1} has fewer than 3 vertices")
        command = (
            MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION
            if poly.get("inclusion", True)
            else MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        for v in vertices:
            if not isinstance(v, list) or len(v) < 2:
                raise MissionFileError(path, f"geoFence polygon {k + 1} vertex is not [lat, lon]")
            items.append(
                _checked_item(
                    path,
                    command=command,
                    frame=MavFrame.GLOBAL,
                    param1=float(len(vertices)),
                    lat_deg=_num(v[0], "fence latitude", path),
                    lon_deg=_num(v[1], "fence longitude", path),
                    alt_m=0.0,
                )
            )
    for k, circ in enumerate(circles):
        body = circ.get("circle") if isinstance(circ, dict) else None
        center = body.get("center") if isinstance(body, dict) else None
        if not isinstance(center, list) or len(center) < 2:
            raise MissionFileError(path, f"geoFence circle {k + 1} has no [lat, lon] center")
        assert isinstance(body, dict)
        command = (
            MavCmd.NAV_FENCE_CIRCLE_INCLUSION
            if circ.get("inclusion", True)
            else MavCmd.NAV_FENCE_CIRCLE_EXCLUSION
        )
        items.append(
            _checked_item(
                path,
                command=command,
                frame=MavFrame.GLOBAL,
                param1=_num(body.get("radius"), "fence circle radius", path),
                lat_deg=_num(center[0], "fence latitude", path),
                lon_deg=_num(center[1], "fence longitude", path),
                alt_m=0.0,
            )
        )
    return tuple(items)


def _rally_items(raw: Any, path: Path) -> tuple[MissionItem, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, dict) or not isinstance(raw.get("points", []), list):
        raise MissionFileError(path, "'rallyPoints' has no 'points' list")
    items = []
    for k, point in enumerate(raw.get("points", [])):
        if not isinstance(point, list) or len(point) != 3:
            raise MissionFileError(path, f"rally point {k + 1} is not [lat, lon, alt]")
        items.append(
            _checked_item(
                path,
                command=MavCmd.NAV_RALLY_POINT,
                frame=MavFrame.GLOBAL_RELATIVE_ALT,
                lat_deg=_num(point[0], "rally latitude", path),
                lon_deg=_num(point[1], "rally longitude", path),
                alt_m=_num(point[2], "rally altitude", path),
            )
        )
    return tuple(items)


def _checked_item(path: Path, *, where: str = "", **fields: Any) -> MissionItem:
    try:
        return MissionItem(**fields)
    except MissionError as exc:
        raise MissionFileError(path, f"{where}: {exc}" if where else str(exc)) from None


def read_plan_text(text: str, path: str | os.PathLike[str] = "<plan>") -> Mission:
    """Parse the JSON text of a QGroundControl .plan (`path` only names it in errors)."""
    where = Path(path)
    try:
        doc = parse_json(text)
    except JsonTextError as exc:
        raise MissionFileError(where, str(exc)) from None
    if not isinstance(doc, dict):
        raise MissionFileError(where, "a .plan must be a JSON object")
    if doc.get("fileType") != "Plan":
        raise MissionFileError(
            where, f"fileType is {doc.get('fileType')!r}, expected 'Plan' (a QGC mission plan)"
        )
    if doc.get("version") != 1:
        raise MissionFileError(where, f"plan version {doc.get('version')!r} is not supported (1)")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(where, "has no 'mission' object")
    if mission.get("version") != 2:
        raise MissionFileError(
            where, f"mission version {mission.get('version')!r} is not supported (2)"
        )
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(where, "mission 'items' is not a list")
    items: list[MissionItem] = []
    tagged: dict[int, SprayTarget] = {}
    for k, raw in enumerate(raw_items):
        label = f"item {k + 1}"
        if isinstance(raw, dict) and raw.get("type") == "ComplexItem":
            items.extend(_complex_items(raw, label, where))
        else:
            items.append(_simple_item(raw, label, where))
            target = _spray_target(raw.get("sprayTarget"), label, where)
            if target is not None:
                tagged[len(items) - 1] = target
    home = mission.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise MissionFileError(where, "'plannedHomePosition' is not [lat, lon, alt]")
    lat, lon, alt = (_num(v, "plannedHomePosition", where) for v in home)
    firmware_type = _int(mission.get("firmwareType", 0), "firmwareType", where)
    firmware = _FIRMWARE_BY_TYPE.get(firmware_type, "generic")
    try:
        return Mission(
            items=tuple(items),
            home_lat_deg=lat,
            home_lon_deg=lon,
            home_alt_m=0.0 if math.isnan(alt) else alt,
            firmware=firmware,
            vehicle_type=_int(mission.get("vehicleType", 2), "vehicleType", where),
            cruise_speed_m_s=_num(mission.get("cruiseSpeed", 5.0), "cruiseSpeed", where),
            hover_speed_m_s=_num(mission.get("hoverSpeed", 5.0), "hoverSpeed", where),
            fence=_fence_items(doc.get("geoFence"), where),
            rally=_rally_items(doc.get("rallyPoints"), where),
            spray_targets=_spray_targets(items, tagged),
            start_delay_s=_num(mission.get("sprayStartDelay", 0.0), "sprayStartDelay", where),
        )
    except MissionError as exc:
        raise MissionFileError(where, str(exc)) from None


def _spray_target(raw: Any, where: str, path: Path) -> SprayTarget | None:
    """An item's "sprayTarget" ({"id": ..., "litres": ...}, written by this tool; QGC ignores
    keys it does not know), or None."""
    if raw is None:
        return None
    if not isinstance(raw, dict) or not isinstance(raw.get("id"), str | int):
        raise MissionFileError(path, f"{where} 'sprayTarget' is not an object with an 'id'")
    try:
        litres = _num(raw.get("litres", 0.0), f"{where} litres", path)
        return SprayTarget(target_id=str(raw["id"]), litres=litres)
    except MissionError as exc:
        raise MissionFileError(path, f"{where}: {exc}") from None


def _spray_targets(
    items: list[MissionItem], tagged: dict[int, SprayTarget]
) -> tuple[SprayTarget, ...]:
    """The plants of the spray-on items, when every one of them is tagged (else none)."""
    ons = spray_on_indices(items)
    if not tagged or any(k not in tagged for k in ons):
        if tagged:
            log.warning("the plan names the plants of only some spray items: ids ignored")
        return ()
    return tuple(tagged[k] for k in ons)


def read_plan(path: str | os.PathLike[str]) -> Mission:
    """Read a QGroundControl .plan file."""
    return read_plan_text(_read_text(path), path)


# ---------------------------------------------------------------------------------------------
# .plan writing


def _plan_item(
    item: MissionItem, jump_id: int, target: SprayTarget | None = None
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    mode = _ALTITUDE_MODE.get(item.frame)  # type: ignore[call-overload]
    if mode is not None:
        out["AMSLAltAboveTerrain"] = None
        out["Altitude"] = _json_num(item.alt_m)
        out["AltitudeMode"] = mode
    out["autoContinue"] = item.autocontinue
    out["command"] = item.command
    out["doJumpId"] = jump_id
    out["frame"] = item.frame
    out["params"] = [_json_num(v) for v in (*item.params, item.lat_deg, item.lon_deg, item.alt_m)]
    if target is not None:
        out["sprayTarget"] = {"id": target.target_id, "litres": _json_num(target.litres)}
    out["type"] = "SimpleItem"
    return out


def _targets_by_index(mission: Mission) -> dict[int, SprayTarget]:
    ons = spray_on_indices(mission.items)
    if len(ons) != len(mission.spray_targets):
        return {}
    return dict(zip(ons, mission.spray_targets, strict=True))


def _plan_fence(fence: tuple[MissionItem, ...]) -> dict[str, Any]:
    polygons: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []
    k = 0
    while k < len(fence):
        item = fence[k]
        if item.command in (
            MavCmd.NAV_FENCE_CIRCLE_INCLUSION,
            MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
        ):
            circles.append(
                {
                    "circle": {"center": [item.lat_deg, item.lon_deg], "radius": item.param1},
                    "inclusion": item.command == MavCmd.NAV_FENCE_CIRCLE_INCLUSION,
                    "version": 1,
                }
            )
            k += 1
        elif item.command in (
            MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        ):
            count = int(item.param1)
            group = fence[k : k + count]
            if (
                count < 3
                or len(group) != count
                or any(g.command != item.command or int(g.param1) != count for g in group)
            ):
                raise MissionError(
                    f"fence item {k + 1}: polygon of {item.param1} vertices is incomplete"
                )
            polygons.append(
                {
                    "inclusion": item.command == MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    "polygon": [[g.lat_deg, g.lon_deg] for g in group],
                    "version": 1,
                }
            )
            k += count
        else:
            raise MissionError(f"fence item {k + 1} has command {item.command}, not a fence")
    return {"circles": circles, "polygons": polygons, "version": 2}


def plan_to_json(mission: Mission) -> str:
    """The .plan text (QGC layout, 4-space indent) of `mission`."""
    for k, r in enumerate(mission.rally):
        if r.command != MavCmd.NAV_RALLY_POINT or not r.has_position:
            raise MissionError(f"rally item {k + 1} is not a positioned rally point")
    modes = {_ALTITUDE_MODE.get(i.frame) for i in mission.items if i.has_position}  # type: ignore[call-overload]
    modes.discard(None)
    targets = _targets_by_index(mission)
    doc = {
        "fileType": "Plan",
        "geoFence": _plan_fence(mission.fence),
        "groundStation": "spray-gcs",
        "mission": {
            "cruiseSpeed": mission.cruise_speed_m_s,
            "firmwareType": FIRMWARE_TYPES[mission.firmware],
            "globalPlanAltitudeMode": 1 if modes <= {1} else 0,
            "hoverSpeed": mission.hover_speed_m_s,
            "items": [_plan_item(it, k + 1, targets.get(k)) for k, it in enumerate(mission.items)],
            "plannedHomePosition": [
                mission.home_lat_deg,
                mission.home_lon_deg,
                mission.home_alt_m,
            ],
            "vehicleType": mission.vehicle_type,
            "version": 2,
        },
        "rallyPoints": {
            "points": [[r.lat_deg, r.lon_deg, _json_num(r.alt_m)] for r in mission.rally],
            "version": 2,
        },
        "version": 1,
    }
    if mission.start_delay_s > 0.0:  # ours, as "sprayTarget" is: QGC ignores an unknown key
        doc["mission"]["sprayStartDelay"] = _json_num(mission.start_delay_s)  # type: ignore[index]
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


def write_plan(mission: Mission, path: str | os.PathLike[str]) -> Path:
    """Write `mission` as a QGroundControl .plan, atomically."""
    try:
        text = plan_to_json(mission)
    except (MissionError, ValueError) as exc:
        raise MissionFileError(path, f"cannot write this mission: {exc}") from None
    return write_atomic(path, text)


# ---------------------------------------------------------------------------------------------
# QGC WPL 110


def _wpl_float(value: float) -> str:
    return "NaN" if math.isnan(value) else repr(float(value))  # NaN: .NET, Qt and C all parse it


def _wpl_row(index: int, item: MissionItem, current: int) -> str:
    lat = 0.0 if math.isnan(item.lat_deg) else item.lat_deg
    lon = 0.0 if math.isnan(item.lon_deg) else item.lon_deg
    cols = [
        str(index),
        str(current),
        str(item.frame),
        str(item.command),
        *(_wpl_float(p) for p in item.params),
        _wpl_float(lat),
        _wpl_float(lon),
        _wpl_float(item.alt_m),
        "1" if item.autocontinue else "0",
    ]
    return "\t".join(cols)


def wpl_to_text(mission: Mission) -> str:
    """The QGC WPL 110 text: header, home as row 0, then the items (CRLF line ends)."""
    rows = [WPL_HEADER, _wpl_row(0, mission.home_item(), 1)]
    rows += [_wpl_row(k + 1, it, 0) for k, it in enumerate(mission.items)]
    return "\r\n".join(rows) + "\r\n"


def _parse_wpl_row(fields: list[str], lineno: int, path: Path) -> MissionItem:
    try:
        frame, command = int(fields[2]), int(fields[3])
        numbers = [float(f) for f in fields[4:11]]
        autocontinue = int(float(fields[11])) != 0
    except ValueError:
        raise MissionFileError(path, f"line {lineno}: a column is not a number") from None
    p1, p2, p3, p4, lat, lon, alt = numbers
    return _checked_item(
        path,
        where=f"line {lineno}",
        command=command,
        frame=frame,
        param1=p1,
        param2=p2,
        param3=p3,
        param4=p4,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=alt,
        autocontinue=autocontinue,
    )


def read_wpl_text(
    text: str, path: str | os.PathLike[str] = "<wpl>", *, firmware: str = "ardupilot"
) -> Mission:
    """Parse QGC WPL 110 text (CRLF or LF, tabs; spaces tolerated between columns)."""
    where = Path(path)
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise MissionFileError(where, f"no '{WPL_HEADER}' header on the first line")
    version = lines[0].split()[-1]
    if version != "110":
        raise MissionFileError(where, f"WPL version {version!r} is not supported (110)")
    rows: list[MissionItem] = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        row = line.strip()  # a trailing tab or space is not a 13th column
        fields = row.split("\t") if "\t" in row else row.split()
        fields = [f.strip() for f in fields]
        if len(fields) != 12:
            raise MissionFileError(
                where, f"line {lineno} has {len(fields)} columns, a WPL row needs 12"
            )
        if fields[0] != str(len(rows)):
            raise MissionFileError(
                where,
                f"line {lineno}: row index {_short(fields[0])} where {len(rows)} is next "
                "(rows are numbered 0, 1, 2 ... in order: the vehicle flies them in file order)",
            )
        rows.append(_parse_wpl_row(fields, lineno, where))
    if not rows:
        raise MissionFileError(where, "has no home row (row 0)")
    home = rows[0]
    try:
        return Mission(
            items=tuple(rows[1:]),
            home_lat_deg=home.lat_deg,
            home_lon_deg=home.lon_deg,
            home_alt_m=home.alt_m,
            firmware=firmware,
        )
    except MissionError as exc:
        raise MissionFileError(where, str(exc)) from None


def read_wpl(path: str | os.PathLike[str], *, firmware: str = "ardupilot") -> Mission:
    """Read a QGC WPL 110 waypoint file (row 0 is the home)."""
    return read_wpl_text(_read_text(path), path, firmware=firmware)


def write_wpl(mission: Mission, path: str | os.PathLike[str]) -> Path:
    """Write `mission` as QGC WPL 110 (home row 0, CRLF), atomically."""
    return write_atomic(path, wpl_to_text(mission), newline="")


# ---------------------------------------------------------------------------------------------
# by content / by suffix


def read_mission(path: str | os.PathLike[str]) -> Mission:
    """Read a .plan or a WPL file, recognised by its content."""
    text = _read_text(path)
    start = text.lstrip()
    if start.startswith("QGC WPL"):
        return read_wpl_text(text, path)
    if start[:1].isdigit():  # WPL rows without their header line
        raise MissionFileError(
            path, f"looks like waypoint rows but the first line is not the '{WPL_HEADER}' header"
        )
    if not start.startswith(("{", "[")):
        raise MissionFileError(
            path, f"neither a QGC .plan (JSON) nor a '{WPL_HEADER}' waypoint file"
        )
    return read_plan_text(text, path)


WRITERS: dict[str, Callable[[Mission, str | os.PathLike[str]], Path]] = {
    ".plan": write_plan,
    ".waypoints": write_wpl,
    ".txt": write_wpl,
    ".wpl": write_wpl,
}


def mission_text(mission: Mission, path: str | os.PathLike[str]) -> tuple[str, str]:
    """(text, newline) of `mission` in the format `path`'s suffix asks for, for writers that
    put several files in place together (planner.atomic.atomic_paths)."""
    suffix = Path(path).suffix.lower()
    if suffix not in WRITERS:
        raise MissionFileError(path, "unknown mission file type: use .plan or .waypoints")
    try:
        if WRITERS[suffix] is write_plan:
            return plan_to_json(mission), "\n"
        return wpl_to_text(mission), ""
    except (GcsError, ValueError) as exc:
        raise MissionFileError(path, f"cannot write this mission: {exc}") from None


def write_mission(mission: Mission, path: str | os.PathLike[str]) -> Path:
    """Write by suffix: .plan -> QGC plan; .waypoints/.txt/.wpl -> WPL 110."""
    writer = WRITERS.get(Path(path).suffix.lower())
    if writer is None:
        raise MissionFileError(path, "unknown mission file type: use .plan or .waypoints")
    try:
        return writer(mission, path)
    except MissionFileError:
        raise
    except GcsError as exc:
        raise MissionFileError(path, str(exc)) from None
