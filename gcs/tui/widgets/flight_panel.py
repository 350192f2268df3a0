"""FlightPanel: the watched flight as a HUD (mode, arm, item, plants, litres, battery, height,
distance home, link) with the flight keys; hidden until a flight starts."""

from __future__ import annotations

from rich.markup import escape
from textual.widgets import Static

from gcs.mavlink.flight import FlightStatus

KEYS_HINT = "r RTL  b pause  g go on  n land (each key twice)  c stop watching"
SIM_HINT = "the validation flight in the simulator (c cancels it)"


def hud_text(
    status: FlightStatus, *, simulated: bool = False, drone: int | None = None, others: str = ""
) -> str:
    """Three short lines, as Mission Planner's HUD groups them; the last one says which keys
    act (the vehicle's flight) or that this is the simulator's validation flight."""

    def num(value: float | None, fmt: str, unit: str = "") -> str:
        return "?" if value is None else f"{value:{fmt}}{unit}"

    litres = num(status.litres_to_spray_l, ".2f", " L")
    who = "" if drone is None else f"drone {drone}  "
    return (
        who + f"[b]{status.mode}[/b] {'[red]ARMED[/]' if status.armed else 'disarmed'}  "
        f"item {status.item}/{status.items_total}  "
        f"sprayed {status.sprayed}/{status.plants_total} ({litres} to go)\n"
        f"battery {num(status.battery_pct, '.0f', ' %')}  "
        f"height {num(status.height_m, '.1f', ' m')}  "
        f"home {num(status.distance_home_m, '.0f', ' m')}  "
        f"link {num(status.link_quality_pct, '.0f', ' %')}  t {status.flight_time_s:.0f} s\n"
        f"[dim]{SIM_HINT if simulated else KEYS_HINT}[/dim]"
        + (f"\n{escape(others)}" if others else "")
        + (f"\n{escape(status.last_text)}" if status.last_text else "")
    )


class FlightPanel(Static):
    """The app calls show(status) at each telemetry snapshot."""

    def show(
        self, status: FlightStatus, *, simulated: bool = False, drone: int | None = None,
        others: str = "",
    ) -> None:  # fmt: skip
        self.display = True
        self.update(hud_text(status, simulated=simulated, drone=drone, others=others))
