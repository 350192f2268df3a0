"""JSON text parsed with one typed error for everything a hostile file can do to `json.loads`:
malformed text, nesting deep enough to exhaust the recursion limit, integers longer than
Python's 4300-digit conversion limit. Readers turn `JsonTextError` into their own file error."""

from __future__ import annotations

import json
from typing import Any

__all__ = ["MAX_JSON_BYTES", "JsonTextError", "parse_json"]

#: mission plans and field files are kilobytes to a few megabytes; refuse what cannot be one
MAX_JSON_BYTES = 256 * 1024 * 1024


class JsonTextError(ValueError):
    """The text is not JSON this tool can read; the message says why (no file name)."""


def parse_json(text: str) -> Any:
    """`json.loads(text)`, or JsonTextError with a one-line reason."""
    if len(text) > MAX_JSON_BYTES:
        raise JsonTextError(f"{len(text) / 1e6:.0f} MB of JSON is far larger than a plan or field")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise JsonTextError(
            f"not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})"
        ) from None
    except RecursionError:
        raise JsonTextError("JSON nested too deeply to be a plan or GeoJSON") from None
    except ValueError as exc:  # e.g. an integer beyond the int/str conversion limit
        raise JsonTextError(f"unreadable JSON value ({str(exc).splitlines()[0]})") from None
