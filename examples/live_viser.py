"""Watch and steer the closed loop live in the browser (viser), through the Python API.

Shows how to
  1. choose the live settings (solver, energy law, gains, push, speed factor),
  2. build the closed loop (`LiveSession`: controller + hybrid simulator),
  3. serve it (`LiveApp`): the loop runs in its own thread in real time while the page
     shows the robot, the SLIP's springs (coloured by force) and the planned swing-foot
     path, with the controls and live plots of CoM height and energy,
  4. command the session from Python as the GUI does (here: a push after one second).

If the walking controller cannot start or fails, the page says why (and so does the
line printed here) and waits for Reset.

Run:  python examples/live_viser.py [--port 8080 --solver fl --seconds 30]
"""

from __future__ import annotations

import argparse
import time

from wbc.apps.live import LiveApp, LiveSession, LiveSettings
from wbc.solvers import available_solvers


def main(argv: list[str] | None = None) -> int:
    """Serve the live view; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, default=8080, help="TCP port")
    parser.add_argument("--solver", default="fl", choices=available_solvers())
    parser.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl+C)")
    args = parser.parse_args(argv)

    session = LiveSession(LiveSettings(solver=args.solver, push_force=400.0))
    app = LiveApp(session, port=args.port).start()
    print(f"open {app.url}  ({session.summary}; Ctrl+C stops)")
    end = None if args.seconds is None else time.monotonic() + args.seconds
    pushed = False
    try:
        while end is None or time.monotonic() < end:
            time.sleep(0.05)
            if not pushed and app.snapshot is not None and app.snapshot.t > 1.0:
                session.push()  # as the Push button: the settings' force, angle, duration
                pushed = True
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    print(f"t = {session.time:.2f} s simulated; {app.fps:.0f} frames/s, RTF {app.rtf:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
