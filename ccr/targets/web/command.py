"""``ccr view SCRIPT_OR_PLAN``: compile, serve the page, recompile on every save."""

from __future__ import annotations

import argparse
import functools
import os
import sys
import threading
import time
import webbrowser
from pathlib import Path

from ccr.cli import EXIT_BAD_INPUT, EXIT_OK, jobs_option
from ccr.compile import plan_of
from ccr.frontend.srcloc import display_name
from ccr.targets.web.server import ViewServer, ViewState
from ccr.targets.web.show import Build, ShowSource

#: How often the watched files are looked at. Polling a handful of stat() calls is cheap and sees
#: every way an editor saves (in place, or write-and-rename, which inotify watches must chase).
POLL_S = 0.1
DEFAULT_PORT = 8765


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``ccr view``."""
    view = subparsers.add_parser(
        "view",
        help="show a script or plan in the browser, recompiling on every save",
        description="Compile the show (with the fit cache), serve the simulator page on 127.0.0.1 and "
        "open the browser. The script and the files it loads are watched: on save the page updates "
        "in place at the same show time; a script error shows in the page, over the last good plan.",
    )
    view.add_argument("show", metavar="SCRIPT_OR_PLAN", help="a show script (.py) or a plan file (.json)")
    view.add_argument(
        "--port", type=_port, default=DEFAULT_PORT, metavar="P",
        help=f"local port (default {DEFAULT_PORT}; 0 picks a free one)",
    )
    view.add_argument("--no-browser", action="store_true", help="only print the page's address")
    view.add_argument(
        "--out", default="out", metavar="DIR", help="the fit cache lives in DIR/.ccr-cache (default ./out)"
    )
    view.add_argument("--no-cache", action="store_true", help="re-fit every path (ignore DIR/.ccr-cache)")
    view.add_argument("--no-verify", action="store_true", help="skip verification (no collision marks)")
    jobs_option(view, "fit a script's paths in N processes")


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, not {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"a port lies in 0..65535, not {port}")
    return port


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted; 2 when the show file or the port is unusable."""
    path = Path(args.show)
    shown = display_name(str(path))
    if not path.is_file():
        print(f"ccr: error: no show at {shown}: give a script (.py) or a plan file (.json)", file=sys.stderr)
        return EXIT_BAD_INPUT
    cache = None if args.no_cache else Path(args.out) / ".ccr-cache"
    source = ShowSource(path, functools.partial(plan_of, cache_dir=cache, jobs=args.jobs), cache, not args.no_verify)
    state = ViewState(shown)
    try:
        server = ViewServer(args.port, state)
    except OSError as exc:
        print(
            f"ccr: error: cannot serve on 127.0.0.1:{args.port} ({exc.strerror}); try another --port, "
            "or --port 0 for any free one",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    watcher = Watcher(source, state)
    watcher.rebuild()
    url = f"http://127.0.0.1:{server.port}/"
    print(f"ccr view: {shown} at {url} (Ctrl-C to stop)", flush=True)
    serving = threading.Thread(target=server.serve_forever, name="ccr-view-http", daemon=True)
    serving.start()
    if not args.no_browser:
        webbrowser.open(url)
    try:
        watcher.watch_forever()
    finally:
        server.shutdown()
        server.server_close()
    return EXIT_OK


class Watcher:
    """Rebuilds the show whenever one of the files of the last build changes."""

    def __init__(self, source: ShowSource, state: ViewState) -> None:
        self.source = source
        self.state = state
        self._stamps: dict[Path, tuple[int, int, int] | None] = {}

    def rebuild(self) -> Build:
        """Compile now, publish the result, and watch the files this build read."""
        started = time.perf_counter()
        # Stamps from before the build: a save while compiling must still trigger the next one.
        before = {p: _stamp(p) for p in (*self._stamps, self.source.path.resolve())}
        build = self.source.build()
        watched = [display_name(str(p)) for p in build.watched]
        if build.page is not None and build.plan is not None:
            version = self.state.publish_plan(build.page, watched)
            took = time.perf_counter() - started
            print(f"ccr view: version {version} ({took:.2f} s)", flush=True)
            if self.source.verify:
                found = self.source.check(build.plan)
                self.state.publish_findings(version, found)
                errors = sum(d.severity == "error" for d in found)
                print(
                    f"ccr view: version {version} verified: {errors} errors, {len(found) - errors} warnings "
                    f"({time.perf_counter() - started:.2f} s)",
                    flush=True,
                )
        else:
            self.state.publish_errors(build.errors, watched)
            for diag in build.errors:
                print(diag.format(), file=sys.stderr, flush=True)
        self._stamps = {p: before[p] if p in before else _stamp(p) for p in build.watched}
        return build

    def changed(self) -> bool:
        """True when a watched file differs from what the last build read."""
        return any(_stamp(p) != s for p, s in self._stamps.items())

    def watch_forever(self) -> None:
        """Poll the files; rebuild once a change has settled (editors write in several steps)."""
        while True:
            time.sleep(POLL_S)
            if self.changed():
                before = {p: _stamp(p) for p in self._stamps}
                time.sleep(POLL_S / 2)
                if before == {p: _stamp(p) for p in self._stamps}:
                    self.rebuild()


def _stamp(path: Path) -> tuple[int, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size, st.st_ino)
