#!/usr/bin/env python3
"""Watch a running neuromesh mesh live and move its arm, from Python.

    neuromesh run launch/two_dof.toml --clock realtime --duration 0 --out results/live   # prints "mesh: NAME"
    python3 examples/python/move_and_watch.py --mesh NAME --to 0.5,-0.3 --duration 2

Subscribes to `plant/state` (every tick of the plant), sends a minimum-jerk
move through the mesh's control service (what `neuromesh ctl move` does),
and watches until the arm has been at rest on the target for `--settle`
seconds. Prints a line per second and, at the end, one JSON line: the ticks
received (and any gap), the launcher's answer, and each joint's distance
from the target. Exits 1 if the move was refused or the arm did not get
within --tolerance of the target.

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
    p.add_argument("--to", required=True, help="target of every joint, comma-separated (rad, m for a prismatic joint)")
    p.add_argument("--duration", type=float, default=2.0, help="how long the move takes, s")
    p.add_argument("--settle", type=float, default=1.5, help="how long to watch after the move ends, s")
    p.add_argument("--tolerance", type=float, default=1e-3, help="how close to the target counts as there, rad or m")
    p.add_argument("--timeout", type=float, default=60.0, help="give up after this long, s (wall clock)")
    a = p.parse_args()
    to = [float(x) for x in a.to.split(",")]

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    node = nm.open_mesh(a.mesh, iox2)
    plant = (
        node.service_builder(iox2.ServiceName.new(nm.service_name(a.mesh, "plant/state")))
        .publish_subscribe(nm.PlantState)
        .open()
    )
    sub = plant.subscriber_builder().buffer_size(1024).create()
    client = nm.control_client(node, a.mesh, iox2)

    received, gaps, last_tick, last = 0, 0, None, None
    pending, answer, end_time = None, None, None
    t_wall, next_print = time.monotonic(), 0.0
    while time.monotonic() - t_wall < a.timeout:
        while True:
            sample = sub.receive()
            if sample is None:
                break
            s = sample.payload().contents
            if last_tick is not None and s.tick != last_tick + 1:
                gaps += 1
            last_tick = s.tick
            received += 1
            last = (s.tick, s.time, [s.q[j] for j in range(s.joints)], [s.u[j] for j in range(s.joints)])
            sample.delete()
        if last is None:
            time.sleep(0.01)
            continue
        if pending is None and answer is None:
            pending = client.send_copy(nm.move_request(to, a.duration))
        if pending is not None:
            response = pending.receive()
            if response is not None:
                r = response.payload().contents
                answer = {"ok": bool(r.ok), "message": nm.text(r.message)}
                print(f"launcher: {answer['message']}", flush=True)
                response.delete()
                pending = None
                if not answer["ok"]:
                    break
                # "... ends at t = 7.120 s (tick 2848)"
                end_time = float(answer["message"].split("ends at t = ")[1].split(" s")[0])
        if last[1] >= next_print:
            next_print = last[1] + 1.0
            qs = ", ".join(f"{q:+.4f}" for q in last[2])
            print(f"t = {last[1]:7.3f} s  tick {last[0]}  q = [{qs}]", flush=True)
        if end_time is not None and last[1] >= end_time + a.settle:
            break
        time.sleep(0.005)

    errors = [abs(q - target) for q, target in zip(last[2], to)] if last else []
    report = {"received": received, "gaps": gaps, "answer": answer, "end_time": end_time, "t": last[1] if last else None, "errors": errors}
    print(json.dumps(report), flush=True)
    done = answer is not None and answer["ok"] and end_time is not None and last[1] >= end_time + a.settle
    return 0 if done and all(e <= a.tolerance for e in errors) else 1


if __name__ == "__main__":
    sys.exit(main())
