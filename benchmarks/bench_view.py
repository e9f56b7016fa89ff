"""The simulator page: plan transfer size, time to first frame, frames per second, save-to-page.

    python benchmarks/bench_view.py [--robots 8 32] [--instructions 200 50] [--seed 1]

For each generated show (``bench_compile.generate_show``; the 32-robot one on a 40 x 5 m stage
so that every robot keeps its own 2.5 x 2.5 m cell) it starts a real ``ccr view`` on 127.0.0.1,
opens the page in headless Chromium (Debian's package, through Playwright) and measures, against
references in the same run:

- transfer: the page's plan (JSON part + float32 samples, raw and gzipped) against plan.json;
- first frame: navigation start to the first drawn frame of the plan, against the same browser
  only fetching and parsing plan.json (what any page that read plan.json would pay first);
- playing at 10x: frames per second and the mean drawing time per frame, against the 16.7 ms
  budget of 60 fps, in both views;
- save to page (warm fit cache): writing a one-line change until the page draws the new plan, and
  until its verification marks are in, against a warm in-process ``compile_file`` of the same show.
"""

from __future__ import annotations

import argparse
import functools
import gzip
import statistics
import sys
import tempfile
import threading
import time
import urllib.request
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bench_compile  # noqa: E402  (the show generator lives beside this file)

from ccr.compile import compile_file  # noqa: E402
from tests.targets.web.browser import chromium, open_page  # noqa: E402
from tests.targets.web.viewer import Viewer, start_viewer  # noqa: E402

PLAY_S = 3.0
SAVES = 3


def _fetch(url: str, gz: bool) -> int:
    req = urllib.request.Request(url, headers={"Accept-Encoding": "gzip"} if gz else {})
    with urllib.request.urlopen(req, timeout=60) as resp:
        return len(resp.read())


def _generate(robots: int, instructions: int, seed: int) -> str:
    if robots > 8:
        # One 2.5 m cell per robot: the generator's cells follow its stage width.
        bench_compile.STAGE_WIDTH = 2.5 * ((robots + 1) // 2)
    try:
        text, _ = bench_compile.generate_show(robots, instructions, seed)
    finally:
        bench_compile.STAGE_WIDTH = 10.0
    return text


def _first_frame(browser: Any, viewer: Viewer, plan_json: str) -> tuple[float, float]:
    """Best of 3: (page's first frame, reference fetch + JSON.parse of plan.json), in ms."""
    frames, refs = [], []
    with tempfile.TemporaryDirectory(prefix="ccr-bench-ref-") as folder:
        (Path(folder) / "plan.json").write_text(plan_json)
        (Path(folder) / "ref.html").write_text("<!doctype html><title>reference</title>")
        handler = functools.partial(_QuietFiles, directory=folder)
        with ThreadingHTTPServer(("127.0.0.1", 0), handler) as ref_server:
            threading.Thread(target=ref_server.serve_forever, daemon=True).start()
            ref_url = f"http://127.0.0.1:{ref_server.server_address[1]}/"
            for _ in range(3):
                page = open_page(browser, viewer.url)
                page.wait_for_function("() => window.ccr.stats().firstFrameMs !== null")
                frames.append(page.evaluate("() => window.ccr.stats().firstFrameMs"))
                page.goto(ref_url + "ref.html")
                refs.append(
                    page.evaluate(
                        "async () => { const t0 = performance.now(); const r = await fetch('plan.json');"
                        " const d = await r.json(); return d.robots.length >= 0 ? performance.now() - t0 : -1; }"
                    )
                )
                page.close()
            ref_server.shutdown()
    return min(frames), min(refs)


class _QuietFiles(SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:
        """Quiet."""


#: Drawing cost without the frame clock: the best of 10 batches of 20 seek-and-draw calls (the
#: least disturbed batch on a shared machine): (whole frame, of it the side panel's update).
_FRAME_COST = """(view) => {
  window.ccr.setView(view);
  let t = 1, best = [Infinity, 0];
  for (let b = 0; b < 10; b++) {
    const s0 = window.ccr.stats();
    for (let k = 0; k < 20; k++) { t = (t + 3.7) % 200; window.ccr.seek(t); }
    const s1 = window.ccr.stats(), all = (s1.drawMs - s0.drawMs) / 20, panel = (s1.panelMs - s0.panelMs) / 20;
    if (all < best[0]) best = [all, panel];
  }
  return best;
}"""


def _playing(browser: Any, viewer: Viewer, view: str) -> tuple[float, float, list[float]]:
    """(frames per second, mean ms drawing one frame) while playing at 10x, and the frame cost."""
    page = open_page(browser, viewer.url)
    cost = page.evaluate(_FRAME_COST, view)
    page.evaluate(f"() => {{ window.ccr.setView('{view}'); window.ccr.seek(1); window.ccr.setRate(10); }}")
    page.evaluate("() => window.ccr.play()")
    time.sleep(0.5)
    f0 = page.evaluate("() => [window.ccr.stats(), performance.now()]")
    time.sleep(PLAY_S)
    f1 = page.evaluate("() => [window.ccr.stats(), performance.now()]")
    page.close()
    frames = f1[0]["frames"] - f0[0]["frames"]
    fps = frames / ((f1[1] - f0[1]) / 1000.0)
    return fps, (f1[0]["drawMs"] - f0[0]["drawMs"]) / max(frames, 1), cost


def _saves(browser: Any, viewer: Viewer, script: Path) -> tuple[float, float, float]:
    """Median seconds from saving a one-line change to (new plan drawn, its verification shown),
    and of the page's own part (installing the new plan: panels, script, first draw)."""
    page = open_page(browser, viewer.url)
    base = script.read_text()
    drawn, verified, install = [], [], []
    for k in range(SAVES):
        before = page.evaluate("() => window.ccr.version()")
        t0 = time.perf_counter()
        script.write_text(base + f"wait(r0, {0.5 + 0.1 * k:.1f})\n")
        page.wait_for_function(f"() => window.ccr.version() > {before}", timeout=120_000, polling=10)
        drawn.append(time.perf_counter() - t0)
        install.append(page.evaluate("() => window.ccr.stats().installMs") / 1000.0)
        page.wait_for_function("() => window.ccr.verified()", timeout=600_000, polling=10)
        verified.append(time.perf_counter() - t0)
        time.sleep(0.3)
    page.close()
    return statistics.median(drawn), statistics.median(verified), statistics.median(install)


def measure(browser: Any, robots: int, instructions: int, seed: int, verify: bool) -> dict[str, Any]:
    """Every figure for one generated show."""
    with tempfile.TemporaryDirectory(prefix="ccr-bench-view-") as tmp:
        script = Path(tmp) / "show.py"
        script.write_text(_generate(robots, instructions, seed))
        out = Path(tmp) / "out"
        started = time.perf_counter()
        viewer = start_viewer(script, out, *([] if verify else ["--no-verify"]))
        try:
            cold = time.perf_counter() - started
            viewer.wait_version(0, timeout=600)
            t0 = time.perf_counter()
            plan = compile_file(script, cache_dir=out / ".ccr-cache").plan
            warm = time.perf_counter() - t0
            plan_json = plan.dumps()
            meta, samples = viewer.url + "api/plan", viewer.url + "api/samples?v=1"
            meta_raw, meta_gz = _fetch(meta, False), _fetch(meta, True)
            smp_raw, smp_gz = _fetch(samples, False), _fetch(samples, True)
            first, ref = _first_frame(browser, viewer, plan_json)
            fps_top, draw_top, cost_top = _playing(browser, viewer, "top")
            fps_aud, draw_aud, cost_aud = _playing(browser, viewer, "audience")
            drawn, verified, install = _saves(browser, viewer, script)
        finally:
            viewer.stop()
    return {
        "robots": robots, "instructions": instructions, "duration": plan.duration,
        "samples": len(plan.robots[0].samples.t), "cold_start_s": cold,
        "plan_json_mb": len(plan_json.encode()) / 1e6,
        "plan_json_gz_mb": len(gzip.compress(plan_json.encode(), 1)) / 1e6,
        "page_mb": (meta_raw + smp_raw) / 1e6, "page_gz_mb": (meta_gz + smp_gz) / 1e6,
        "first_frame_ms": first, "ref_parse_ms": ref,
        "fps_top": fps_top, "draw_top_ms": draw_top, "fps_audience": fps_aud, "draw_audience_ms": draw_aud,
        "cost_top_ms": cost_top, "cost_audience_ms": cost_aud,
        "save_drawn_s": drawn, "save_verified_s": verified, "page_install_s": install, "warm_compile_s": warm,
    }


def report(rows: list[dict[str, Any]]) -> None:
    """Markdown tables of the figures."""
    print("\n| show | show time s | samples/robot | plan.json MB (gz) | page MB (gz) | size ratio | "
          "first frame ms | plan.json fetch+parse ms | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['robots']} x {r['instructions']} | {r['duration']:.0f} | {r['samples']} | "
              f"{r['plan_json_mb']:.1f} ({r['plan_json_gz_mb']:.1f}) | {r['page_mb']:.1f} ({r['page_gz_mb']:.1f}) | "
              f"{r['page_gz_mb'] / r['plan_json_mb']:.3f} | {r['first_frame_ms']:.0f} | {r['ref_parse_ms']:.0f} | "
              f"{r['first_frame_ms'] / r['ref_parse_ms']:.2f} |")
    print("\n| show | fps top | draw ms top | fps audience | draw ms audience | frame ms top (panel) | "
          "frame ms audience (panel) | stage / 16.7 ms (worst) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        (top, top_panel), (aud, aud_panel) = r["cost_top_ms"], r["cost_audience_ms"]
        worst = max(top - top_panel, aud - aud_panel)
        print(f"| {r['robots']} x {r['instructions']} | {r['fps_top']:.0f} | {r['draw_top_ms']:.2f} | "
              f"{r['fps_audience']:.0f} | {r['draw_audience_ms']:.2f} | {top:.2f} ({top_panel:.2f}) | "
              f"{aud:.2f} ({aud_panel:.2f}) | {worst / (1000 / 60):.2f} |")
    print("\n| show | save to drawn s | of which page install s | save to verified s | warm compile s | "
          "drawn / warm compile |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['robots']} x {r['instructions']} | {r['save_drawn_s']:.2f} | {r['page_install_s']:.2f} | "
              f"{r['save_verified_s']:.2f} | {r['warm_compile_s']:.2f} | "
              f"{r['save_drawn_s'] / r['warm_compile_s']:.2f} |")


def main() -> None:
    """Measure and print."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, nargs="+", default=[8, 32])
    ap.add_argument("--instructions", type=int, nargs="+", default=[200, 50],
                    help="instructions per robot, one per --robots entry")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-verify-above", type=int, default=8, help="run ccr view --no-verify above this many robots")
    args = ap.parse_args()
    rows = []
    with chromium() as browser:
        for n, m in zip(args.robots, args.instructions, strict=True):
            rows.append(measure(browser, n, m, args.seed, verify=n <= args.no_verify_above))
            print(rows[-1], flush=True)
    report(rows)


if __name__ == "__main__":
    main()
