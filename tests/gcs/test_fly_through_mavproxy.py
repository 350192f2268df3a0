"""`gcs upload` and `gcs fly` through MAVProxy used as the field's router (the SITL is MAVProxy's
master, our ground station one of its --out links, MAVProxy's own wp/param/mode modules loaded
and watching): a router nobody here wrote between the two, which forwards both ways, adds its
own heartbeat (system 255) and may answer or interleave traffic. The flight must complete and
the SITL's own sprayer log show every plant sprayed once."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sitl_helpers import free_udp_port, running_sitl
from test_fly import spray_mission, sprays_per_plant

from gcs.cli import main
from gcs.mission.files import write_plan

pytest.importorskip("MAVProxy")
MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which(
    "mavproxy.py"
)
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed")


def test_upload_and_fly_through_mavproxy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert MAVPROXY is not None
    mission = spray_mission(3)
    plan = write_plan(mission, tmp_path / "m.plan")
    report = tmp_path / "flight.json"
    vehicle_port, gcs_port = free_udp_port(), free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{vehicle_port}", speedup=10.0) as sitl:
        router = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpout:127.0.0.1:{vehicle_port}",
             f"--out=udpout:127.0.0.1:{gcs_port}", f"--state-basedir={tmp_path}",
             "--default-modules=wp,param,mode,cmdlong,misc", "--nowait", "--daemon"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            cwd=tmp_path, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )  # fmt: skip
        try:
            url = f"udpin:127.0.0.1:{gcs_port}"
            time.sleep(1.0)
            assert main(["upload", str(plan), "--connect", url, "--timeout", "20"]) == 0
            rc = main(["fly", str(plan), "--connect", url, "--yes", "--report", str(report)])
            spray_log = list(sitl.ap.spray_log)
        finally:
            router.terminate()
            try:
                router.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                router.kill()
    out = capsys.readouterr()
    assert rc == 0, out.out + out.err
    assert "mission completed: 3/3 plants sprayed" in out.out
    assert sprays_per_plant(spray_log, mission) == {f"vine-{k}": 1 for k in range(1, 4)}
