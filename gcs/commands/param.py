"""`gcs param get|set|show --connect URL [NAME [VALUE]]`: the vehicle's parameters.

`get NAME` prints one parameter, `set NAME VALUE` sets it and prints the value the vehicle
stored (read back from its PARAM_VALUE), `show [PATTERN]` lists every parameter whose name
matches the glob (case-insensitive; all without a pattern).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from gcs.commands._args import add_link_arguments
from gcs.errors import ParamError
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.link import Link, parse_signing_key
from gcs.mavlink.params import ParamValue, check_name, list_params, read_param, set_param


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("param", help="read, set or list the vehicle's parameters")
    parser.add_argument("action", choices=("get", "set", "show"), help="what to do")
    parser.add_argument("name", nargs="?", help="parameter name (get, set) or glob (show)")
    parser.add_argument("value", nargs="?", help="new value (set)")
    add_link_arguments(parser)
    parser.set_defaults(func=run)


def _line(p: ParamValue) -> str:
    return f"{p.name:<16} {p.text():>14}  {p.type_name}"


def _value(text: str) -> float:
    try:
        number = float(text)
    except ValueError:
        raise ParamError(f"the value {text!r} is not a number") from None
    if not math.isfinite(number):
        raise ParamError(f"the value {text!r} is not a finite number")
    return number


def run(args: argparse.Namespace) -> int:
    if args.action in ("get", "set") and not args.name:
        raise ParamError(f"{args.action} needs a parameter NAME")
    if args.action == "set" and args.value is None:
        raise ParamError("set needs NAME and VALUE")
    if args.action != "set" and args.value is not None:
        raise ParamError(f"{args.action} takes no VALUE")
    if args.action != "show":
        check_name(args.name)
    value = _value(args.value) if args.action == "set" else 0.0
    parse_connection(args.connect)
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    with Link(args.connect, signing_key=key) as link:
        link.wait_vehicle(args.timeout)
        if args.action == "get":
            print(_line(read_param(link, args.name)))
        elif args.action == "set":
            before, after = set_param(link, args.name, value)
            print(f"{_line(after)}  (was {before.text()})")
        else:
            found = list_params(link, args.name or "*")
            for p in found:
                print(_line(p))
            if not found:
                print(f"no parameter matches {args.name!r}", file=sys.stderr)
                return 1
    return 0
