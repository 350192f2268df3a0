"""MAVProxy (an independent ground station, run as a subprocess) against our SITL: parameters,
`wp load` of a QGC WPL 110 file and `wp list`, with a second ground station on the same port."""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from sitl_helpers import HOME, free_udp_port, running_sitl

pytest.importorskip("MAVProxy")

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which(
    "mavproxy.py"
)
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py not installed")


class MavProxy:
    """mavproxy.py with its console on pipes: `run(command)`, `expect(pattern)`."""

    def __init__(self, master: str, workdir: Path) -> None:
        assert MAVPROXY is not None
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master={master}", f"--state-basedir={workdir}",
             "--default-modules=wp,param,cmdlong,mode,misc", "--nowait"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=workdir, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        self.output: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def run(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 15.0) -> re.Match[str]:
        end = time.monotonic() + timeout_s
        regex = re.compile(pattern)
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.output.append(line)
            found = regex.search(line)
            if found:
                return found
        tail = "\n".join(self.output[-30:])
        raise AssertionError(f"MAVProxy never printed {pattern!r}; last output:\n{tail}")

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()  # end of input: MAVProxy exits
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5.0)


@contextmanager
def mavproxy(master: str, workdir: Path) -> Iterator[MavProxy]:
    proxy = MavProxy(master, workdir)
    try:
        yield proxy
    finally:
        proxy.close()


def test_mavproxy_downloads_shows_and_sets_parameters(tmp_path: Path) -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, mavproxy(
        f"udpout:127.0.0.1:{port}", tmp_path
    ) as proxy:
        count = proxy.expect(r"Received (\d+) parameters", 20.0)
        assert int(count.group(1)) == sitl.ap.params.count  # not "0/0 params"
        proxy.run("param show WPNAV_SPEED")
        shown = proxy.expect(r"WPNAV_SPEED\s+([\d.]+)")
        assert float(shown.group(1)) == sitl.ap.params.get("WPNAV_SPEED")
        proxy.run("param set RTL_ALT 2500")
        end = time.monotonic() + 5.0
        while sitl.ap.params.get("RTL_ALT") != 2500.0 and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.3)  # the PARAM_VALUE echo reaches MAVProxy's cache
        proxy.run("param show RTL_ALT")
        assert float(proxy.expect(r"RTL_ALT\s+([\d.]+)").group(1)) == 2500.0
        assert sitl.ap.params.get("RTL_ALT") == 2500.0


def _wpl(path: Path) -> list[tuple[float, float, float]]:
    """A QGC WPL 110 file: home, takeoff, two waypoints, spray on/off, RTL."""
    points = [(HOME[0] + 1.234567e-4, HOME[1] + 2.345678e-4, 10.0),
              (HOME[0] + 3.456789e-4, HOME[1] + 1.111111e-4, 12.5)]  # fmt: skip
    rows = [
        (0, 1, 0, 16, 0, HOME[0], HOME[1], 0.0),
        (1, 0, 3, 22, 0, 0.0, 0.0, 10.0),
        (2, 0, 3, 216, 1, 0.0, 0.0, 0.0),
        (3, 0, 3, 16, 0, *points[0]),
        (4, 0, 3, 16, 0, *points[1]),
        (5, 0, 3, 216, 0, 0.0, 0.0, 0.0),
        (6, 0, 3, 20, 0, 0.0, 0.0, 0.0),
    ]
    lines = ["QGC WPL 110"]
    for seq, current, frame, cmd, p1, lat, lon, alt in rows:
        lines.append(f"{seq}\t{current}\t{frame}\t{cmd}\t{p1}\t0\t0\t0\t{lat:.8f}\t{lon:.8f}"
                     f"\t{alt:.6f}\t1")  # fmt: skip
    path.write_text("\n".join(lines) + "\n")
    return points


def test_mavproxy_wp_load_and_list_with_a_second_ground_station(tmp_path: Path) -> None:
    wpl = tmp_path / "mission.txt"
    points = _wpl(wpl)
    port = free_udp_port()
    dronekit = pytest.importorskip("dronekit")
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, mavproxy(
        f"udpout:127.0.0.1:{port}", tmp_path
    ) as proxy:
        proxy.expect(r"Received \d+ parameters", 20.0)
        # a second ground station (DroneKit) on the same port while MAVProxy uploads
        watcher = dronekit.connect(f"udpout:127.0.0.1:{port}", wait_ready=True, timeout=20)
        try:
            proxy.run(f"wp load {wpl}")
            proxy.expect(r"Loaded 7 waypoints")
            proxy.expect(r"MISSION_ACK.*ACCEPTED")
            stored = sitl.ap.server.lists[0]
            assert len(stored) == 7
            for item, (lat, lon, alt) in zip((stored[3], stored[4]), points, strict=True):
                # MAVProxy truncates degrees * 1e7 when it builds MISSION_ITEM_INT: within 1
                assert abs(item.x - lat * 1e7) <= 1.0 and abs(item.y - lon * 1e7) <= 1.0
                assert item.z == pytest.approx(alt, abs=0.01)
            proxy.run("wp list")
            proxy.expect(r"Requesting 7 waypoints")
            row = r"^(\d+) (\d+) ([-\d.]+) ([-\d.]+) ([-\d.]+) p1="
            listed = [proxy.expect(row) for _ in range(7)]
            assert [int(m.group(1)) for m in listed] == [16, 22, 216, 16, 16, 216, 20]
            assert float(listed[3].group(3)) == pytest.approx(points[0][0], abs=1e-7)
            assert float(listed[4].group(4)) == pytest.approx(points[1][1], abs=1e-7)
            # the watcher kept its link through the upload
            assert watcher.last_heartbeat is not None and watcher.last_heartbeat < 2.0
        finally:
            watcher.close()
