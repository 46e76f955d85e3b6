"""`wbc live`: the walking biped in the browser, live (a viser server on this machine).

Prints the URL to open; the page shows the robot, the SLIP's springs and the planned
swing-foot path, and has the controls (solver, energy law, gains, push, pause / step /
reset, speed) and live plots. Runs until Ctrl+C, or for ``--seconds``.
"""

from __future__ import annotations

import argparse
import ipaddress
import socket
import time

from wbc.commands.argtypes import count, real
from wbc.exceptions import SimulationError

HELP = "live browser view of the walking biped: controls, push, plots (viser)"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of `wbc live`."""
    parser.add_argument(
        "--host", type=host_address, default="127.0.0.1", help="interface (default 127.0.0.1)"
    )
    parser.add_argument(
        "--port", type=count(0, 65535), default=8080, metavar="P", help="TCP port (default 8080)"
    )
    parser.add_argument("--solver", default="fl", metavar="S", help="fl, nullspace, wqp, hqp")
    parser.add_argument(
        "--speed",
        type=real(0.0, 100.0, open_lo=True),
        default=1.0,
        metavar="X",
        help="speed factor (default 1)",
    )
    parser.add_argument(
        "--seconds",
        type=real(0.0, 1e7),
        metavar="T",
        help="stop after T seconds (default: Ctrl+C)",
    )


def host_address(text: str) -> str:
    """An IP address of this machine, or a name that resolves to one (``localhost``)."""
    try:
        ipaddress.ip_address(text)
    except ValueError:
        if not text or any(c.isspace() for c in text):
            raise argparse.ArgumentTypeError(f"{text!r} is not a host address") from None
        try:
            socket.getaddrinfo(text, None)
        except OSError:
            raise argparse.ArgumentTypeError(f"cannot resolve the host {text!r}") from None
    return text


def _check_bindable(host: str, port: int) -> None:
    """Refuse, in one line, an address the server could not listen on (viser would try
    other ports or wait instead of saying so)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise SimulationError(
                f"cannot listen on {host}:{port}: {exc.strerror or exc}"
            ) from None


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted (or `--seconds`); returns 0."""
    from wbc.apps.live import LiveApp, LiveSession, LiveSettings

    settings = LiveSettings(solver=args.solver, speed=args.speed)
    port, seconds = args.port, args.seconds
    _check_bindable(args.host, port)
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
