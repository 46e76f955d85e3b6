"""`wbc live`: the walking biped in the browser, live (a viser server on this machine).

Prints the URL to open; the page shows the robot, the SLIP's springs and the planned
swing-foot path, and has the controls (solver, energy law, gains, push, pause / step /
reset, speed) and live plots. Runs until Ctrl+C, or for ``--seconds``.
"""

from __future__ import annotations

import argparse
import time

from wbc.exceptions import InvalidParameterError

HELP = "live browser view of the walking biped: controls, push, plots (viser)"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of `wbc live`."""
    parser.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1)")
    parser.add_argument("--port", default="8080", metavar="P", help="TCP port (default 8080)")
    parser.add_argument("--solver", default="fl", metavar="S", help="fl, nullspace, wqp, hqp")
    parser.add_argument("--speed", default="1", metavar="X", help="speed factor (default 1)")
    parser.add_argument("--seconds", metavar="T", help="stop after T seconds (default: Ctrl+C)")


def _number(option: str, text: str, kind: type = float) -> float:
    try:
        return kind(text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise InvalidParameterError(f"{option} must be {what}, got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted (or `--seconds`); returns 0."""
    from wbc.apps.live import LiveApp, LiveSession, LiveSettings

    settings = LiveSettings(solver=args.solver, speed=_number("--speed", args.speed))
    port = _number("--port", args.port, int)
    seconds = None if args.seconds is None else _number("--seconds", args.seconds)
    app = LiveApp(LiveSession(settings), host=args.host, port=port)
    print(f"wbc live: open {app.url} ({app.session.summary})", flush=True)
    if seconds is None:
        app.serve_forever()
        return 0
    app.start()
    try:
        time.sleep(max(0.0, seconds))
    finally:
        app.stop()
    return 0
