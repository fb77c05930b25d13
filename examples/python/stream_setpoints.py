#!/usr/bin/env python3
"""Stream joint-position setpoints to a running neuromesh mesh, from Python.

    neuromesh run launch/two_dof.toml --clock realtime --duration 0 --out results/live   # prints "mesh: NAME"
    python3 examples/python/stream_setpoints.py --mesh NAME --seconds 6

What `neuromesh ctl stream` does (docs/reference.md, "Streamed
setpoints"), as a live client would: a sine of every joint about where the
arm is, sent at --rate Hz, each send moved off the rate's grid by up to
--jitter s at random, each setpoint stamped with the time it was taken, on the mesh's
`reference/setpoints`; the reference generator follows each within the
joints' limits. The stream's last setpoint is marked its end: the
reference comes to rest there. Prints one JSON line: what was sent (count,
span, the intervals' rate and extremes) and the sine (centre, amplitude,
frequency, phase per joint) so a caller can compare the arm with it.

Needs iceoryx2's Python package, the crate's version: pip install iceoryx2==0.10.0
"""

import argparse
import json
import math
import os
import random
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import neuromesh_ipc as nm  # noqa: E402

iox2 = nm.iceoryx2()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mesh", required=True, help='the mesh name `neuromesh run` printed ("mesh: NAME")')
    p.add_argument("--seconds", type=float, default=6.0, help="how long to stream, s")
    p.add_argument("--rate", type=float, default=50.0, help="setpoints a second")
    p.add_argument("--jitter", type=float, default=0.01, help="each send is at i/rate plus a uniform random [-jitter, +jitter], s")
    p.add_argument("--amplitude", type=float, default=0.2, help="the sine's amplitude, rad (or m)")
    p.add_argument("--frequency", type=float, default=0.5, help="the sine's frequency, Hz")
    p.add_argument("--seed", type=int, help="the jitter's random seed (default: from the clock)")
    a = p.parse_args()
    if not 0 < a.rate or not 0 <= a.jitter <= 0.5 / a.rate:
        raise SystemExit("--rate must be positive and --jitter at most half of 1/rate")
    seed = a.seed if a.seed is not None else time.monotonic_ns()
    rng = random.Random(seed)

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    node = nm.open_mesh(a.mesh, iox2)
    r = nm.ask(nm.control_client(node, a.mesh, iox2), nm.status_request(), 3.0)
    if r is None:
        raise SystemExit(f"mesh {a.mesh!r}: the launcher did not answer within 3 s")
    n = r.motion.joints
    centre = [r.motion.q[j] for j in range(n)]
    phase = [j * math.pi / 3 for j in range(n)]
    publisher, nudge = nm.setpoint_publisher(node, a.mesh, iox2)

    def q_at(t):
        w = 2 * math.pi * a.frequency
        return [centre[j] + a.amplitude * (math.sin(w * t + phase[j]) - math.sin(phase[j])) for j in range(n)]

    def send(seq, t, q, flags=0):
        sp = nm.Setpoint(seq=seq, t=t, count=n, flags=flags)
        for j, v in enumerate(q):
            sp.q[j] = v
        publisher.send_copy(sp)
        nudge.notify()  # the generator takes it now, not at the gateway's next wake-up

    t0 = time.monotonic()
    sent, times = 0, []
    while True:
        now = time.monotonic()
        t = now - t0
        if t > a.seconds:
            break
        send(sent, t, q_at(t))
        sent += 1
        times.append(t)
        # The next on the rate's grid, moved by the jitter (never before this one).
        due = t0 + sent / a.rate + rng.uniform(-a.jitter, a.jitter)
        time.sleep(max(0.0, due - time.monotonic()))
    # The stream at rest where it ended: its last setpoint again, marked the end.
    send(sent, times[-1] + 1e-3, q_at(times[-1]), nm.SETPOINT_END)
    time.sleep(0.05)  # the generator's next look, before this port goes
    gaps = [b - c for c, b in zip(times, times[1:])]
    print(json.dumps({
        "sent": sent,
        "seconds": times[-1],
        "rate_hz": (len(times) - 1) / (times[-1] - times[0]),
        "interval_ms": {"min": 1e3 * min(gaps), "max": 1e3 * max(gaps)},
        "seed": seed,
        "centre": centre,
        "amplitude": a.amplitude,
        "frequency": a.frequency,
        "phase": phase,
        "last": q_at(times[-1]),
    }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
