"""`wbc bench`: time per control step of each solver on the paper's biped.

Prints median, p90, p99 and max per solver and phase in microseconds, the floor step,
the machine, the hybrid simulator's real-time factor and closed-loop walks (or one
JSON object with ``--json``). What is timed and how: `wbc.apps.bench`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from wbc.commands.argtypes import count, real

HELP = "time one control step (model update + solve) of every solver on the biped"



def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of `wbc bench`."""
    parser.add_argument(
        "--samples", type=count(1, 10**7), default=2000, help="timed steps per phase"
    )
    parser.add_argument(
        "--quick", action="store_true", help="200 samples per phase, 1 s of simulation"
    )
    parser.add_argument(
        "--solvers", nargs="+", metavar="NAME", help="solvers to time (default: all)"
    )
    parser.add_argument("--no-sim", action="store_true", help="skip the simulator benchmark")
    parser.add_argument(
        "--walk-seconds",
        type=real(0.0, 3600.0, open_lo=True),
        default=2.0,
        metavar="T",
        help="simulated time of each closed-loop walking run (default 2 s)",
    )
    parser.add_argument(
        "--stages",
        action="store_true",
        help="also time the stages of a step (update, tasks, QP backend, rest) per solver",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; print a table or (``--json``) one JSON object."""
    from wbc.apps.bench import (
        STAGES,
        biped_scenario,
        collector_paused,
        machine,
        simulator,
        time_floor,
        time_solvers,
        time_stages,
        walk_rtf,
    )
    from wbc.exceptions import UnknownNameError
    from wbc.solvers import available_solvers

    samples = 200 if args.quick else args.samples
    solvers = args.solvers or available_solvers()
    for name in solvers:
        if name not in available_solvers():
            raise UnknownNameError("solver", name, available_solvers())
    t0 = time.perf_counter()

    def say(line: str) -> None:  # progress on stderr: stdout stays the table or the JSON
        print(f"[bench] {line} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)

    scenario = biped_scenario()
    warmup = min(50, samples)
    say(f"timing {', '.join(solvers)}: {samples} steps per phase each")
    with collector_paused():
        timed = time_solvers(scenario, solvers, samples, warmup)
        floor = time_floor(scenario, samples, warmup)
        stages = None
        if args.stages:
            say("timing the stages of a step")
            stages = time_stages(scenario, solvers, samples)
    result: dict[str, Any] = {
        "samples": samples,
        "model_update": timed.pop("model_update"),
        "set_targets": timed.pop("set_targets"),
        "solvers": timed,
        "floor": {"fl_single_fused": floor},
        "machine": machine(),
    }
    if stages is not None:
        result["stages"] = stages
    seconds = 0.5 if args.quick else args.walk_seconds
    if args.no_sim:
        result["simulator"] = result["walk"] = {"skipped": "--no-sim"}
    else:
        say("timing the simulator")
        result["simulator"] = simulator(args.quick)
        say(f"closed-loop walks of {seconds:g} s simulated time per solver")
        result["walk"] = walk_rtf(solvers, seconds, say)
    say("done")
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
        return 0
    m = result["machine"]
    print(f"{m['cpu']}, {m['cores']} cores (load {m['load_average_1min']:.1f}); Python "
          f"{m['python']}, numpy {m['numpy']}, pinocchio {m['pinocchio']}, "
          f"proxsuite {m['proxsuite']}")  # fmt: skip
    print(f"control step = model update + solve, {samples} samples per phase [us]")
    cols = ("median_us", "p90_us", "p99_us", "max_us", "cpu_median_us")
    print(f"{'':<12} {'phase':>8} {'median':>9} {'p90':>9} {'p99':>9} {'max':>9} "
          f"{'cpu med':>9} {'ref':>6}")  # fmt: skip
    u = result["model_update"]
    print(
        f"{'model update':<12} {'all':>8}" + "".join(f"{u[c]:>10.1f}" for c in cols)
        + f" {u['reference_us']:>6.1f}"
    )  # fmt: skip
    for name, r in result["solvers"].items():
        for phase, p in [*r["phases"].items(), ("all", r)]:
            fail = f"  ({p['failures']} failed)" if p.get("failures") else ""
            ref = f"{r['reference_us']:>6.1f}" if phase == "all" else ""
            values = "".join(f"{p[c]:>10.1f}" for c in cols)
            print(f"{name:<12} {phase:>8}{values} {ref}{fail}")
    tg = result["set_targets"]
    print(f"{'set targets':<12} {'all':>8}{tg['median_us']:>10.1f}{tg['p90_us']:>10.1f}"
          "   (the tasks' targets and rates, before each step, not in its time)")  # fmt: skip
    fused = result["floor"]["fl_single_fused"]
    print(f"{'fl fused':<12} {'single':>8}{fused['median_us']:>10.1f}{fused['p90_us']:>10.1f}"
          "   (floor: the same step by hand, no framework; see fused_fl_single)")  # fmt: skip
    if "stages" in result:
        print("stages of a step, medians [us] (the tasks timed alone, see time_stages)")
        print(f"{'':<12} {'phase':>8}" + "".join(f"{s:>9}" for s in STAGES))
        for name, phases in result["stages"].items():
            for phase, st in phases.items():
                print(f"{name:<12} {phase:>8}" + "".join(f"{st[s]:>9.1f}" for s in STAGES))
    for name, r in result["walk"].items():
        if isinstance(r, dict):
            print(f"closed loop {name:<10} real-time factor {r['rtf']:.3f} ({r['outcome']})")
    sim = result["simulator"]
    if "skipped" in sim:
        print(f"simulator: skipped ({sim['skipped']})")
    else:
        for key in ("hold", "stepping"):
            r = sim.get(key)
            if isinstance(r, dict) and "real_time_factor" in r:
                print(f"simulator {key}: real-time factor {r['real_time_factor']:.2f}, the plant "
                      f"alone {r['plant_real_time_factor']:.2f} (its PD controller "
                      f"{r['controller_us_per_period']:.1f} us a period)")  # fmt: skip
    return 0
