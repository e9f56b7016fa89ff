"""The simulator page in a real headless Chromium: drawn poses are plan.json's, time runs forwards,
backwards and at the rate asked, both views draw, a saved edit reaches the page and a script
error shows its line over the last good plan; live poses are drawn as ghosts.

Screenshots of both views go to ``$CCR_SCREENSHOTS`` (default: the test's temporary folder).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ccr.compile import compile_file
from tests.targets.web.browser import chromium, open_page, require_browser
from tests.targets.web.viewer import ROOT, Viewer, start_viewer

# The example, plus one line that walks the lamp onto the trapdoor: a diagnostic to click.
EXTRA = "moveTo(lamp, 0, 0.6, south)\n"


@pytest.fixture(scope="module")
def show(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("show")
    script = folder / "show.py"
    script.write_text((ROOT / "examples" / "three_robots.py").read_text() + EXTRA)
    return script


@pytest.fixture(scope="module")
def viewer(show: Path) -> Iterator[Viewer]:
    require_browser()
    v = start_viewer(show, show.parent / "out")
    yield v
    v.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chromium() as b:
        yield b


@pytest.fixture
def page(browser: Any, viewer: Viewer) -> Iterator[Any]:
    p = open_page(browser, viewer.url)
    yield p
    assert p.page_errors == []
    p.close()


def _plan_doc(script: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(compile_file(script, cache_dir=script.parent / "out" / ".ccr-cache").plan.dumps())
    return doc


def _angle(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_drawn_poses_are_plan_json_samples(page: Any, show: Path) -> None:
    doc = _plan_doc(show)
    n = len(doc["robots"][0]["samples"]["t"])
    for i in [0, 1, 250, 1234, 2100, 3333, n // 2, n - 2, n - 1]:
        t = i * doc["dt"]
        state = page.evaluate(f"() => {{ window.ccr.seek({t}); return window.ccr.state(); }}")
        assert state["t"] == pytest.approx(min(t, doc["duration"]))
        if t > doc["duration"]:
            continue
        for robot, drawn in zip(doc["robots"], state["robots"], strict=True):
            s = robot["samples"]
            assert drawn["name"] == robot["name"]
            assert drawn["x"] == pytest.approx(s["x"][i], abs=2e-6)
            assert drawn["y"] == pytest.approx(s["y"][i], abs=2e-6)
            assert _angle(drawn["heading"], s["heading"][i]) < 1e-3


def test_between_samples_the_page_follows_the_motion(page: Any, show: Path) -> None:
    plan = compile_file(show, cache_dir=show.parent / "out" / ".ccr-cache").plan
    times = np.array([0.013, 7.771, 20.005, 41.239, 63.58, 88.888])
    for t in times:
        state = page.evaluate(f"() => {{ window.ccr.seek({t}); return window.ccr.state(); }}")
        for rp, drawn in zip(plan.robots, state["robots"], strict=True):
            exact = rp.state_at(np.array([t]))
            # Linear between 20 ms samples: well under a millimetre and a tenth of a degree.
            assert drawn["x"] == pytest.approx(exact.x[0], abs=5e-4)
            assert drawn["y"] == pytest.approx(exact.y[0], abs=5e-4)
            assert _angle(drawn["heading"], float(exact.heading[0])) < 0.1


def _clock(page: Any) -> tuple[float, float, float]:
    """(show time, the page's clock at its last frame, the page's clock now), in seconds."""
    t, frame_at, now = page.evaluate("() => [window.ccr.state().t, window.ccr.stats().frameAt, performance.now()]")
    return float(t), float(frame_at) / 1000.0, float(now) / 1000.0


@pytest.mark.parametrize("rate", [0.5, 4.0, -2.0])
def test_play_runs_time_at_the_rate_asked(page: Any, rate: float) -> None:
    page.evaluate(f"() => {{ window.ccr.seek(50); window.ccr.setRate({rate}); window.ccr.play(); }}")
    time.sleep(0.3)
    t0, f0, w0 = _clock(page)
    time.sleep(1.5)
    t1, f1, w1 = _clock(page)
    state = page.evaluate("() => window.ccr.state()")
    page.evaluate("() => window.ccr.pause()")
    assert state["playing"] and state["rate"] == rate
    # Show time advances by rate x the frames' clock (backwards for a negative rate) ...
    assert (t1 - t0) / (f1 - f0) == pytest.approx(rate, rel=1e-6)
    # ... and that clock is the wall clock, to a frame or two (frames come late on a busy machine).
    assert (t1 - t0) / (w1 - w0) == pytest.approx(rate, rel=0.25)
    assert page.evaluate("() => window.ccr.state().playing") is False


def test_reverse_play_stops_at_the_start(page: Any) -> None:
    page.evaluate("() => { window.ccr.seek(0.5); window.ccr.setRate(-5); window.ccr.play(); }")
    page.wait_for_function("() => !window.ccr.state().playing", timeout=5000)
    assert page.evaluate("() => window.ccr.state().t") == 0


def test_keys_drive_the_transport(page: Any) -> None:
    page.evaluate("() => { window.ccr.seek(10); window.ccr.setRate(1); }")
    page.keyboard.press("ArrowRight")
    assert page.evaluate("() => window.ccr.state().t") == pytest.approx(10.02)
    page.keyboard.press("Shift+ArrowLeft")
    assert page.evaluate("() => window.ccr.state().t") == pytest.approx(9.02)
    page.keyboard.press("r")
    state = page.evaluate("() => window.ccr.state()")
    assert state["playing"] and state["rate"] == -1
    page.keyboard.press(" ")
    assert page.evaluate("() => window.ccr.state().playing") is False
    page.keyboard.press("v")
    assert page.evaluate("() => window.ccr.state().view") == "audience"


def test_bad_calls_say_what_is_expected(page: Any) -> None:
    for call, words in [("setRate(0)", "non-zero"), ("setView('side')", '"top" or "audience"'), ("seek('x')", "finite")]:
        message = page.evaluate(f"() => {{ try {{ window.ccr.{call}; return ''; }} catch (e) {{ return e.message; }} }}")
        assert words in message
    page.evaluate("() => window.ccr.setRate(50)")
    assert page.evaluate("() => window.ccr.state().rate") == 10  # clamped to the 0.1x-10x range


_PIXELS = """() => {
  const c = document.getElementById('stage'), g = c.getContext('2d');
  const d = g.getImageData(0, 0, c.width, c.height).data, cells = new Array(64).fill(0);
  let lit = 0;
  for (let y = 0; y < c.height; y += 2) for (let x = 0; x < c.width; x += 2) {
    const i = (y * c.width + x) * 4, v = d[i] + d[i + 1] + d[i + 2];
    if (Math.abs(v - (16 + 17 + 20)) > 12) { lit++; cells[Math.floor(8 * y / c.height) * 8 + Math.floor(8 * x / c.width)]++; }
  }
  return {lit, cells, total: (c.width * c.height) / 4};
}"""


def test_both_views_draw_different_pictures(page: Any) -> None:
    page.evaluate("() => { window.ccr.seek(40.5); window.ccr.setView('top'); }")
    top = page.evaluate(_PIXELS)
    page.evaluate("() => window.ccr.setView('audience')")
    assert page.evaluate("() => window.ccr.state().view") == "audience"
    audience = page.evaluate(_PIXELS)
    for picture in (top, audience):
        assert picture["lit"] > 0.2 * picture["total"]  # the stage fills a good part of the canvas
    moved = sum(abs(a - b) for a, b in zip(top["cells"], audience["cells"], strict=True))
    assert moved > 0.2 * top["lit"]


def test_screenshots_of_both_views(page: Any, tmp_path: Path) -> None:
    out = Path(os.environ.get("CCR_SCREENSHOTS") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    page.evaluate("() => { window.ccr.seek(40.5); window.ccr.setView('top'); }")
    page.screenshot(path=str(out / "view-top.png"))
    page.evaluate("() => window.ccr.setView('audience')")
    page.screenshot(path=str(out / "view-audience.png"))
    for name in ("view-top.png", "view-audience.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (out / name).stat().st_size > 20_000


def test_diagnostics_are_listed_marked_and_clickable(page: Any) -> None:
    page.wait_for_function("() => window.ccr.verified()")  # verification follows the plan
    items = page.locator("#diags li")
    texts = items.all_inner_texts()
    found = [i for i, text in enumerate(texts) if "forbidden-area" in text and "trapdoor" in text]
    assert found, texts
    page.evaluate("() => window.ccr.seek(0)")
    items.nth(found[0]).click()
    meta = page.evaluate("() => fetch('/api/plan').then(r => r.json())")
    diag = next(d for d in meta["diagnostics"] if d["code"] == "forbidden-area" and "trapdoor" in d["message"])
    assert page.evaluate("() => window.ccr.state().t") == pytest.approx(diag["t_start"])
    assert page.locator("#robots tr.hl").all_inner_texts()[0].split()[0] == "Lamp"
    assert page.locator("#script .ln.diag").count() >= 1


def test_playing_line_is_highlighted(page: Any, show: Path) -> None:
    doc = _plan_doc(show)
    seg = doc["robots"][0]["segments"][3]  # the lamp's fourth instruction
    t = (seg["t_start"] + seg["t_end"]) / 2
    page.evaluate(f"() => window.ccr.seek({t})")
    lines = page.locator("#script .ln.now .no").all_inner_texts()
    assert str(seg["src"]["line"]) in lines


def test_scrolled_script_keeps_its_file_name_readable(page: Any) -> None:
    """The sticky file name stays on top of the lines scrolled under it (each line is its own
    stacking context, so without a z-index the lines painted over the name)."""
    page.evaluate("() => { document.querySelector('#script').scrollTop = 300; }")
    on_top = page.evaluate(
        """() => {
            const name = document.querySelector('#script .file');
            const box = name.getBoundingClientRect();
            const hit = document.elementFromPoint(box.left + box.width / 2, box.top + box.height / 2);
            return hit === name || name.contains(hit);
        }"""
    )
    assert page.evaluate("() => document.querySelector('#script').scrollTop") > 0
    assert on_top


def test_live_poses_are_drawn_as_ghosts(page: Any, viewer: Viewer, show: Path) -> None:
    doc = _plan_doc(show)
    dt = doc["dt"]
    i_now, i_late = 1250, 1225  # every robot is where the plan had it half a second earlier
    robots = []
    for robot in doc["robots"]:
        s = robot["samples"]
        robots.append({"name": robot["name"], "x": s["x"][i_late], "y": s["y"][i_late], "heading": s["heading"][i_late]})
    robots[0]["lateness"] = 0.25  # the lamp's conductor says how late it is
    assert viewer.post("/api/live", {"t": i_now * dt, "robots": robots})[0] == 204
    page.wait_for_function("() => window.ccr.ghosts().length === 4")
    ghosts = {g["name"]: g for g in page.evaluate("() => window.ccr.ghosts()")}
    assert ghosts["Lamp"]["lateness"] == 0.25
    moving = [r["name"] for r in doc["robots"] if abs(r["samples"]["x"][i_now] - r["samples"]["x"][i_late]) > 0.05]
    assert {"Chair", "Stool"} <= set(moving)
    for name in moving:
        if name != "Lamp":
            assert ghosts[name]["lateness"] == pytest.approx(0.5, abs=0.03)
    still = [r["name"] for r in doc["robots"] if r["name"] not in moving and r["name"] != "Lamp"]
    assert still and all(ghosts[name]["lateness"] == 0 for name in still)  # where the plan has it
    assert page.locator("#live").inner_text().startswith("live at 25.00 s")
    # A stage event (ccr run) is shown after the poses and stays until the next one.
    event = {"t": 24.9, "kind": "arrived", "robot": "Lamp", "barrier": 2, "text": "Lamp arrived at barrier 2"}
    assert viewer.post("/api/live", {"t": i_now * dt, "robots": robots, "events": [event]})[0] == 204
    page.wait_for_function("() => document.getElementById('live').innerText.includes('24.90 s Lamp arrived at barrier 2')")
    assert viewer.post("/api/live", {"t": i_now * dt + 0.1, "robots": robots})[0] == 204
    page.wait_for_function("() => document.getElementById('live').innerText.startsWith('live at 25.10 s')")
    assert page.locator("#live").inner_text().endswith("Lamp arrived at barrier 2")
    assert viewer.post("/api/live", {"end": True})[0] == 204
    page.wait_for_function("() => window.ccr.ghosts().length === 0")


def test_a_saved_edit_reaches_the_page_at_the_same_time(page: Any, viewer: Viewer, show: Path) -> None:
    before = page.evaluate("() => window.ccr.version()")
    page.evaluate("() => window.ccr.seek(30)")
    text = show.read_text()
    show.write_text(text.replace("moveTo(lamp, 0, 3, south, \"+__-\")", "moveTo(lamp, 0.5, 3, south, \"+__-\")"))
    try:
        page.wait_for_function(f"() => window.ccr.version() > {before}", timeout=30_000)
        state = page.evaluate("() => window.ccr.state()")
        assert state["t"] == 30
        doc = _plan_doc(show)
        i = round(30 / doc["dt"])
        assert state["robots"][0]["x"] == pytest.approx(doc["robots"][0]["samples"]["x"][i], abs=2e-6)
        assert state["robots"][0]["x"] == pytest.approx(0.5, abs=0.05)  # the lamp stands at its new mark
        # An error: the page names the line and keeps the last good plan.
        lines = show.read_text().splitlines()
        bad_line = len(lines) + 1
        show.write_text("\n".join([*lines, "moveTo(lamp, 0, 3, sideways)", ""]))
        page.wait_for_function("() => window.ccr.errors().length > 0", timeout=30_000)
        (error,) = page.evaluate("() => window.ccr.errors()")
        assert f"show.py:{bad_line}" in error and "sideways" in error
        assert page.locator("#banner").is_visible()
        assert page.evaluate("() => window.ccr.version()") == before + 1
        assert page.evaluate("() => window.ccr.state().robots.length") == 4
    finally:
        show.write_text(text)
    page.wait_for_function(f"() => window.ccr.version() > {before + 1}", timeout=30_000)
    assert page.evaluate("() => window.ccr.errors()") == []
    assert not page.locator("#banner").is_visible()
