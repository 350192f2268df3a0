"""Typed ground-station errors; the CLI turns them into one line on stderr and exit 2."""

from __future__ import annotations


class GcsError(Exception):
    """Base of every ground-station error."""


class MissionFileError(GcsError):
    """A mission file (.plan, WPL) is unreadable or malformed."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class MissionError(GcsError):
    """A mission that cannot be built or is invalid (bad frame, command, coordinates)."""


class LinkError(GcsError):
    """The MAVLink connection could not be opened or nothing answered."""


class TransferError(GcsError):
    """A mission upload or download failed."""


class TransferTimeoutError(TransferError):
    """The vehicle stopped answering during a transfer."""


class TransferRejectedError(TransferError):
    """The vehicle answered MISSION_ACK with an error result."""

    def __init__(self, result: int, name: str) -> None:
        self.result = result
        self.result_name = name
        super().__init__(f"vehicle rejected the mission: {name} ({result})")


class VehicleBusyError(TransferRejectedError):
    """MISSION_ACK DENIED: another ground station is uploading to the vehicle."""


class TransferUnconfirmedError(TransferError):
    """Every item was sent but the vehicle's final MISSION_ACK ACCEPTED never arrived (it answered
    a repeated last item with an error instead): only a download can tell whether it is stored."""


class TransferCancelledError(TransferError):
    """The transfer was cancelled by the operator."""


class VerifyError(TransferError):
    """The mission downloaded back differs from the one uploaded."""


class ParamError(GcsError):
    """A parameter could not be read or set (no answer, no such parameter, value refused)."""


class ParamNotFoundError(ParamError):
    """The vehicle has no parameter of that name (or never answered for it)."""


class MissionParamsError(GcsError):
    """The mission needs vehicle parameters that are not set (MIS_OPTIONS ContinueAfterLand)."""
