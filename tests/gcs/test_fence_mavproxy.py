"""MAVProxy's fence and rally modules (an independent client of the mission protocol's FENCE and
RALLY lists) against our SITL: they download the fence and rally points `gcs upload` sent, and
`gcs download` reads back a fence MAVProxy uploaded."""

from __future__ import annotations

from pathlib import Path

import pytest
from sitl_helpers import free_udp_port
from test_mavproxy_interop import MAVPROXY, mavproxy

from gcs.cli import main
from gcs.mission.files import read_mission
from sim.sitl.sitl import Sitl, build_autopilot

pytest.importorskip("MAVProxy")
pytestmark = [pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed"),
              pytest.mark.slow]  # fmt: skip

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def test_mavproxy_lists_the_uploaded_fence_and_rally_and_gcs_reads_its_own(tmp_path: Path) -> None:
    plan = tmp_path / "v.plan"
    assert main(["plan", "--dem", str(MISSIONS / "vineyard/dem.tif"), "--targets",
                 str(MISSIONS / "vineyard/targets.csv"), "--obstacles",
                 str(MISSIONS / "vineyard/rows.geojson"), "--home", "44.59994282,7.90011453",
                 "-o", str(plan), "--no-progress"]) == 0  # fmt: skip
    mission = read_mission(plan)
    port = free_udp_port()
    ap = build_autopilot(home_lat_lon=(mission.home_lat_deg, mission.home_lon_deg),
                         model="kinematic")  # fmt: skip
    sitl = Sitl(ap, f"udpin:127.0.0.1:{port}")
    sitl.start()
    try:
        url = f"udpout:127.0.0.1:{port}"
        assert main(["upload", str(plan), "--connect", url, "--no-progress"]) == 0
        with mavproxy(url, tmp_path) as proxy:
            proxy.run("module load fence")
            proxy.run("module load rally")
            proxy.expect(r"Loaded module rally", 20.0)
            proxy.expect(r"Received \d+ parameters", 30.0)  # linked, the vehicle identified
            proxy.run("fence list")
            proxy.expect(rf"Saved {len(mission.fence)} fence items", 20.0)
            first = mission.fence[0]
            listed = [line for line in proxy.output if line.startswith("5001 0 ")]
            assert listed, proxy.output[-20:]
            lat, lon = (float(v) for v in listed[0].split()[2:4])
            assert (round(lat * 1e7), round(lon * 1e7)) == (round(first.lat_deg * 1e7),
                                                            round(first.lon_deg * 1e7))  # fmt: skip
            proxy.run("rally list")
            proxy.expect(rf"Saved {len(mission.rally)} rally items", 20.0)
            # MAVProxy uploads a fence of its own (a QGC WPL 110 file of fence items)
            mine = tmp_path / "square.txt"
            rows = [f"{k}\t0\t0\t5001\t4\t0\t0\t0\t{la:.7f}\t{lo:.7f}\t0\t1" for k, (la, lo) in
                    enumerate([(44.5998, 7.9000), (44.5998, 7.9004), (44.6002, 7.9004),
                               (44.6002, 7.9000)])]  # fmt: skip
            mine.write_text("QGC WPL 110\n" + "\n".join(rows) + "\n")
            proxy.run(f"fence load {mine}")
            proxy.expect(r"Sent all 4 fence items", 20.0)
        back = tmp_path / "back.plan"
        assert main(["download", "--connect", url, "-o", str(back), "--no-progress"]) == 0
        fence = read_mission(back).fence
        assert [i.command for i in fence] == [5001] * 4 and all(i.param1 == 4 for i in fence)
        assert [round(i.lat_deg, 7) for i in fence] == [44.5998, 44.5998, 44.6002, 44.6002]
    finally:
        sitl.stop()
