"""``ccr view`` as a real process on 127.0.0.1: its endpoints, the live feed, errors and Ctrl-C."""

from __future__ import annotations

import http.client
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from ccr.cli import main
from tests.targets.web.viewer import ROOT, Viewer, start_viewer


@pytest.fixture(scope="module")
def viewer(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Viewer]:
    out = tmp_path_factory.mktemp("view")
    v = start_viewer(ROOT / "examples" / "three_robots.py", out, "--no-verify")
    yield v
    v.stop()


def test_status_and_plan(viewer: Viewer) -> None:
    status = viewer.get("/api/status")
    assert status["version"] == 1 and status["errors"] == []
    assert status["watched"] == ["examples/three_robots.py"]
    meta = viewer.get("/api/plan")
    assert meta["version"] == 1 and [r["name"] for r in meta["robots"]] == ["Lamp", "Chair", "Stool", "Guest"]


def test_live_feed_validates_and_rebroadcasts(viewer: Viewer) -> None:
    good = {"t": 3.5, "robots": [{"name": "Lamp", "x": -3.4, "y": 4.0, "heading": 90.0, "lateness": 0.2}]}
    assert viewer.post("/api/live", good)[0] == 204
    assert viewer.get("/api/live") == good
    status, text = viewer.post("/api/live", {"t": 1, "robots": [{"name": "Lamp", "x": "left", "y": 0, "heading": 0}]})
    assert status == 400 and '"x" must be a number' in text
    status, text = viewer.post("/api/live", {"robots": []})
    assert status == 400 and '"t"' in text
    assert viewer.post("/api/live", {"end": True})[0] == 204
    assert viewer.get("/api/live") == {"end": True}


def test_refuses_other_hosts(viewer: Viewer) -> None:
    url = urlsplit(viewer.url)
    conn = http.client.HTTPConnection(url.hostname or "", url.port, timeout=10)
    conn.request("GET", "/api/status", headers={"Host": "evil.example:80"})
    resp = conn.getresponse()
    assert resp.status == 403
    conn.close()


def test_unknown_route_is_404(viewer: Viewer) -> None:
    url = urlsplit(viewer.url)
    conn = http.client.HTTPConnection(url.hostname or "", url.port, timeout=10)
    conn.request("GET", "/static/../server.py")
    assert conn.getresponse().status == 404
    conn.close()


def test_ctrl_c_exits_130(tmp_path: Path) -> None:
    v = start_viewer(ROOT / "examples" / "meet_and_greet.py", tmp_path, "--no-verify")
    assert v.stop() == 130
    assert not any("Traceback" in line for line in v.stderr)


def test_missing_show_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", "no_such_show.py", "--no-browser"]) == 2
    assert "no show at no_such_show.py" in capsys.readouterr().err


def test_busy_port_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        assert main(["view", str(ROOT / "examples" / "meet_and_greet.py"), "--port", str(port), "--no-browser"]) == 2
    assert "--port 0" in capsys.readouterr().err


def test_bad_port_is_a_usage_error() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "ccr.cli", "view", "x.py", "--port", "70000"],
        check=False, capture_output=True, text=True, timeout=60, cwd=ROOT,
    )
    assert proc.returncode == 2 and "0..65535" in proc.stderr
