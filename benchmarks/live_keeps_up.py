"""Does the live view keep up at speed 1, with a browser rendering the page on this machine?

For each solver: a `LiveSession` at speed 1 with the walking controller, its `LiveApp`
(viser) on a free loopback port, and Debian's Chromium (headless, software WebGL,
driven by Playwright) rendering the page, all on this machine's cores. After a warm-up,
the simulated time advanced over `--seconds` of wall time is the real-time factor
(1 = keeps up); the app's own smoothed figure and its "behind" flag are printed too.

    python benchmarks/live_keeps_up.py [--seconds 10] [--solvers fl wqp] [--json]
                                       [--compute-share 0.9]

Needs ``/usr/bin/chromium`` (Debian's package) and playwright (the test extra).
Exit status 2 with a one-line message when either is missing.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--disable-dev-shm-usage"]  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure(solver: str, seconds: float, warmup: float = 3.0, share: float = 0.9) -> dict:
    """Real-time factor of the live view for `solver` with Chromium on the page
    (`share`: `LiveApp`'s compute_share)."""
    from playwright.sync_api import sync_playwright

    from wbc.apps.live import LiveApp, LiveSession, LiveSettings

    session = LiveSession(LiveSettings(speed=1.0, solver=solver))
    if session.error is not None:
        raise RuntimeError(session.error)
    app = LiveApp(session, port=_free_port(), host="127.0.0.1", compute_share=share).start()
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS, headless=True)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 900})
                page.goto(app.url)
                end = time.monotonic() + 30
                while not app.server.get_clients() and time.monotonic() < end:
                    time.sleep(0.05)
                time.sleep(warmup)
                t0, w0 = session.time, time.perf_counter()
                time.sleep(seconds)
                t1, w1 = session.time, time.perf_counter()
                ended = session.ended
            finally:
                browser.close()
    finally:
        app.stop()
    return {
        "solver": solver,
        "rtf": (t1 - t0) / (w1 - w0),
        "app_rtf": app.rtf,
        "behind": app.behind,
        "fps": app.fps,
        "ended": None if ended is None else str(ended),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured wall time [s]")
    parser.add_argument("--solvers", nargs="+", default=["fl", "nullspace", "wqp", "hqp"])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--compute-share", type=float, default=0.9,
                        help="LiveApp's compute_share (default 0.9)")  # fmt: skip
    args = parser.parse_args()
    if not CHROMIUM.exists():
        print(f"live_keeps_up: {CHROMIUM} not found (Debian's chromium package)", file=sys.stderr)
        return 2
    try:
        import playwright  # noqa: F401
    except ImportError:
        print("live_keeps_up: playwright is not installed (pip install playwright)",
              file=sys.stderr)  # fmt: skip
        return 2
    rows = []
    for solver in args.solvers:
        rows.append(measure(solver, args.seconds, share=args.compute_share))
        print(f"[live] {solver}: real-time factor {rows[-1]['rtf']:.2f}", file=sys.stderr)
    if args.json:
        print(json.dumps({"cores": os.cpu_count(), "seconds": args.seconds,
                          "compute_share": args.compute_share, "runs": rows}))  # fmt: skip
    else:
        print(f"live view at speed 1 with Chromium rendering ({os.cpu_count()} cores, "
              f"{args.seconds:g} s each)")  # fmt: skip
        print("solver      rtf   app rtf  behind  frames/s  ended")
        for r in rows:
            print(f"{r['solver']:10s} {r['rtf']:5.2f} {r['app_rtf']:8.2f}  {r['behind']!s:6s} "
                  f"{r['fps']:8.1f}  {r['ended'] or '-'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
