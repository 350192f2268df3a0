"""gcs.tui.montecarlo_job without the app: the fields read as `gcs validate` reads its options,
one-line errors, the summary's lines in the columns the panel has."""

from __future__ import annotations

import pytest

from gcs.errors import GcsError
from gcs.tui.montecarlo_job import McRequest, limit_lines, monte_carlo_request

pytest.importorskip("sim.scenario")


def test_the_fields_give_the_scenario_gcs_validate_builds_from_the_same_options() -> None:
    from gcs.cli import build_parser
    from gcs.commands._montecarlo import scenario_from_args

    request = monte_carlo_request(" 6 ", "3-7", "270+-20", "Light")
    args = build_parser().parse_args(["validate", "m.plan", "--dem", "d.tif", "--runs", "6",
                                      *request.cli_args()])  # fmt: skip
    scenario, overrides = scenario_from_args(args)
    assert scenario == request.scenario() and overrides == {}
    assert request.seeds() == [0, 1, 2, 3, 4, 5]
    assert request.scenario_text() == "wind 3-7 m/s from 270±20°, light gusts, seeds 0-5"
    calm = monte_carlo_request("1", "", "", "")
    assert calm.scenario_text() == "wind 0 m/s from 270°, no gusts, seed 0"
    assert calm.scenario().wind_speed_m_s.kind == "fixed"


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        (("0", "3-7", "270", "none"), "monte-carlo runs: choose 1..10000, got 0"),
        (("six", "3-7", "270", "none"), "monte-carlo runs: 'six' is not a whole number"),
        (("6", "3-7", "270", "gale"), "monte-carlo gusts: 'gale', use one of none, light, "
                                      "moderate, severe"),
        (("6", "7-3", "270", "none"), "monte-carlo: --wind-speed '7-3': need 0 <= LO <= HI"),
        (("6", "3-7", "west", "none"), "monte-carlo: --wind-from must be DEG+-SPREAD"),
    ],
)  # fmt: skip
def test_a_wrong_field_is_one_line(fields: tuple[str, str, str, str], message: str) -> None:
    with pytest.raises(GcsError) as caught:
        monte_carlo_request(*fields)
    assert str(caught.value).startswith(message) and "\n" not in str(caught.value)


def test_the_limits_fill_the_columns_they_have() -> None:
    interval = {"p": 0.9, "low": 0.699, "high": 0.972, "passed": 18, "runs": 20}
    from gcs.validate.montecarlo import LIMITS

    limits = dict.fromkeys(LIMITS, interval)
    wide = limit_lines(limits, 78)  # 80 columns, the side panel folded
    assert len(wide) == 3 and all(line.count("18/20") == 2 for line in wide)
    beside = limit_lines(limits, 69)  # 120 columns with the side panel
    assert len(beside) == 3 and all(len(line) <= 69 and "18/20" not in line for line in beside)
    assert beside[0].startswith("completion  90.0% (69.9-97.2%)  cross-track 90.0%")
    assert len(limit_lines(limits, 40)) == 6
    assert McRequest(runs=2, wind_speed="5", wind_from="90", gusts="none").first_seed == 0
