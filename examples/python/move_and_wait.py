#!/usr/bin/env python3
"""Move a running neuromesh mesh's arm and wait for the goal, from Python.

    neuromesh run launch/two_dof.toml --clock realtime --duration 0 --out results/live   # prints "mesh: NAME"
    python3 examples/python/move_and_wait.py --mesh NAME --to 0.5,-0.3 --duration 1 --path-tolerance 0.05

What `neuromesh ctl move --wait` does (docs/reference.md, "Waiting for a
move"): sends a minimum-jerk move through the mesh's control service, then
asks the launcher every 20 ms where the move stands (every answer carries
it: CtlResponse.motion, the joints' positions and their largest path error
since the move started). Exits 0 once the move's end tick has passed and
every joint is within --tolerance of its target; 1 when the move is
refused, a joint leaves its path by more than --path-tolerance (the
reference is then brought to rest with a hold), another motion command
replaces it, or --timeout passes. Prints one JSON line at the end: the
outcome, the joint that failed, and each joint's error to its target.

Needs iceoryx2's Python package, the crate's version: pip install iceoryx2==0.10.0
"""

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import neuromesh_ipc as nm  # noqa: E402

iox2 = nm.iceoryx2()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mesh", required=True, help='the mesh name `neuromesh run` printed ("mesh: NAME")')
    p.add_argument("--to", required=True, help="target of every joint, comma-separated (rad, m for a prismatic joint); --to=-0.5,0.8 for a negative first one")
    p.add_argument("--duration", type=float, default=2.0, help="how long the move takes, s")
    p.add_argument("--tolerance", type=float, default=0.01, help="how close to its target every joint must come, rad or m")
    p.add_argument("--timeout", type=float, help="give up this long after the move was sent, s (default: duration + 5)")
    p.add_argument("--path-tolerance", type=float, help="the largest |position - reference| during the move, rad or m")
    a = p.parse_args()
    to = [float(x) for x in a.to.split(",")]
    timeout = a.timeout if a.timeout is not None else a.duration + 5.0

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    node = nm.open_mesh(a.mesh, iox2)
    client = nm.control_client(node, a.mesh, iox2)

    def finish(outcome, **extra):
        print(json.dumps({"outcome": outcome, **extra}), flush=True)
        return 0 if outcome == "reached" else 1

    t0 = time.monotonic()
    r = nm.ask(client, nm.move_request(to, a.duration), 10.0)
    if r is None:
        return finish("no answer", message="the launcher did not answer within 10 s")
    print(f"launcher: {nm.text(r.message)}", flush=True)
    if not r.ok:
        return finish("refused", message=nm.text(r.message))
    ours = (r.motion.start_tick, r.motion.end_tick)
    n = min(len(to), r.motion.joints)
    status = nm.status_request()
    while True:
        r = nm.ask(client, status, 3.0)
        if r is None:
            return finish("mesh ended", message="the launcher stopped answering before the move was done")
        m = r.motion
        if (m.start_tick, m.end_tick) != ours:
            return finish("replaced", message=f"another motion command started at tick {m.start_tick}")
        errors = [m.q[j] - to[j] for j in range(n)]
        if a.path_tolerance is not None:
            worst = max(range(n), key=lambda j: m.path_error[j])
            if not m.path_error[worst] <= a.path_tolerance:
                hold = nm.CtlRequest(command=nm.HOLD)
                hold.motion.command = nm.HOLD
                held = nm.ask(client, hold, 10.0)
                return finish(
                    "path broken",
                    joint=worst + 1,
                    path_error=m.path_error[worst],
                    tick=r.tick,
                    held=bool(held is not None and held.ok),
                    errors=errors,
                )
        if r.tick >= m.end_tick and all(abs(e) <= a.tolerance for e in errors):
            return finish("reached", tick=r.tick, ticks_after_end=r.tick - m.end_tick, errors=errors)
        if time.monotonic() - t0 > timeout:
            worst = max(range(n), key=lambda j: abs(errors[j]))
            return finish("timed out", joint=worst + 1, error=errors[worst], tick=r.tick, errors=errors)
        time.sleep(0.02)


if __name__ == "__main__":
    sys.exit(main())
