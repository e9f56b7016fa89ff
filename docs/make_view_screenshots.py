"""The README's and docs/view.md's screenshots of the simulator page, both views.

    python docs/make_view_screenshots.py     # writes docs/img/view-top.png and docs/img/view-audience.png

Runs ``ccr view examples/three_robots.py`` on 127.0.0.1 and photographs the page in headless
Chromium (Debian's package, through Playwright), as the browser tests do.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.targets.web.browser import chromium, open_page  # noqa: E402
from tests.targets.web.viewer import start_viewer  # noqa: E402

#: The pirouette: the guest turns, chair and stool copy it, the lamp watches.
MOMENT_S = 46.5


def main() -> None:
    """Write both screenshots."""
    out = ROOT / "docs" / "img"
    with tempfile.TemporaryDirectory(prefix="ccr-shots-") as tmp:
        viewer = start_viewer(ROOT / "examples" / "three_robots.py", Path(tmp))
        try:
            with chromium() as browser:
                page = open_page(browser, viewer.url, 1400, 800)
                page.wait_for_function("() => window.ccr.verified()")
                page.check("#ahead")
                page.evaluate(f"() => {{ window.ccr.seek({MOMENT_S}); window.ccr.setView('top'); }}")
                page.screenshot(path=str(out / "view-top.png"))
                page.evaluate("() => window.ccr.setView('audience')")
                page.screenshot(path=str(out / "view-audience.png"))
        finally:
            viewer.stop()
    print(f"wrote {out / 'view-top.png'} and {out / 'view-audience.png'}")


if __name__ == "__main__":
    main()
