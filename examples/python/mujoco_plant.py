#!/usr/bin/env python3
"""An outside plant for `[plant] backend = "external"`: the arm of a URDF, simulated by MuJoCo.

    # the command of a launch file's outside plant ([plant] backend = "external"),
    # run in the launch file's directory:
    python3 ../examples/python/mujoco_plant.py --urdf robots/panda.urdf
    # to which the launcher appends
    #   --mesh NAME --period T --clock lockstep|realtime --joints J1,J2,... --q0 Q1,Q2,...

    # checks, no mesh: the dynamics against Pinocchio's, and a `neuromesh sim`
    # run's torques replayed against the project's simulator
    python3 mujoco_plant.py --urdf launch/robots/panda.urdf \\
        --check-fixture services/config/tests/data/pinocchio-urdf.json
    python3 mujoco_plant.py --urdf launch/robots/panda.urdf --joints panda_joint1,...,panda_joint7 \\
        --check-timeseries results/panda_sim/timeseries.csv

Loads the URDF into MuJoCo with every movable joint off the controlled chain
(`--joints`) made fixed at 0 (its links carried as mass by the link they hang
from, as the project's simulator and Pinocchio's reduced models do), the
visual and collision geometry dropped (MuJoCo would look for the meshes),
contacts and joint-limit constraints off, gravity 9.81 m/s^2 down z. The
URDF's <dynamics damping> is MuJoCo's joint damping and its friction
MuJoCo's frictionloss; nothing else is added (no armature; an overlay beside
the URDF is not read). Each period T it applies the gateway's torques (held
over the period, as `qfrc_applied`) and integrates `--substeps` MuJoCo steps
of T/N (RK4 by default, as the project's own simulator). MuJoCo's warnings
go to stderr (not to a MUJOCO_LOG.TXT).

The plant's side of the protocol (ipc-types/src/plant.rs,
services/plant-external): it publishes its readings on `plant/reading` (q;
dq = MuJoCo's qvel, or NaN with --velocity none; current NaN; time = seq T)
and notifies `plant/reading-event`; it takes torques from `plant/torques`,
woken by `plant/torques-event`. The gateway creates those services: this
script only opens them (retrying for --startup-timeout s). With --velocity
none the gateway differentiates q, as the project's simulated encoder does,
and a lockstep run matches `neuromesh sim`'s (measured: MSE within 1-4 %
over the Panda's 20 s; with dq measured the controllers do better).

  lockstep: reading 0 is the start state (q0, at rest), published again
            every 100 ms until its torques come (the gateway may see it more
            than once); torques answering reading k step one period and
            publish reading k + 1. Torques for any other reading are ignored.
  realtime: the plant's clock paces: at t_k = start + k T it publishes
            reading k, waits for the torques answering it until t_k + 0.9 T
            (then applies the newest it has, holding the last), steps one
            period and sleeps to t_(k+1). Until the first torques come the
            arm is held where it starts (brakes on) and the readings repeat
            the start state. A boundary it was a whole period late for is
            stepped through with the torques held and not published (seq
            jumps). At exit it reports on stderr how late its readings went
            out. At 1 kHz use --spin 100 (and --rt-priority where permitted):
            this VM wakes a sleeper 40-100 us late, often later.

A torque with the STOP flag stops it: a reading flagged STOPPED (the state
as it was, seq one on, time seq T), exit 0. SIGTERM/SIGINT: the same
reading, exit 143/130. A non-finite torque (refused, nothing applied) or a
non-finite MuJoCo state: a reading flagged STOPPED|FAULT (code 7
NON_FINITE_COMMAND or 1 INTEGRATION, the 1-based joint, a message), exit 1;
torques for another number of joints: code 9 PROTOCOL, exit 1. No torques
for --silence s after the first ones, or none within --startup-timeout s of
the first reading: a STOPPED|FAULT reading (code 8 SILENT), exit 3. The
last reading's publisher is kept 0.25 s (iceoryx2 drops untaken samples
with it). Bad arguments or URDF: exit 2.

Needs MuJoCo's and iceoryx2's Python packages: pip install mujoco iceoryx2==0.10.0
(the checks need only mujoco).
"""

import argparse
import ctypes
import gc
import json
import math
import os
import select
import signal
import sys
import time
import tomllib
import xml.etree.ElementTree as ET

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import neuromesh_ipc as nm  # noqa: E402

try:
    import mujoco
    import numpy as np
except ImportError:
    raise SystemExit("needs MuJoCo's Python package: pip install mujoco")

ME = "mujoco_plant"
# MuJoCo's warnings to stderr, not to a MUJOCO_LOG.TXT in the current
# directory (the launch file's).
mujoco.set_mju_user_warning(lambda text: print(f"{ME}: MuJoCo: {text}", file=sys.stderr, flush=True))
# Exit codes (besides 0: stopped on command).
EXIT_FAULT, EXIT_USAGE, EXIT_SILENT = 1, 2, 3
# Lockstep: reading 0 again this often until its torques come, s.
REPUBLISH = 0.1
# Longest wait on an event at once (a signal is noticed within it), s.
MAX_WAIT = 0.05
# Realtime: the torques for reading k are waited for until t_k + ANSWER_BY * T.
ANSWER_BY = 0.9
# After the last reading, the publisher is kept this long, s: iceoryx2 drops
# the samples a subscriber has not taken yet with their publisher, so an
# exit at once could lose the STOPPED reading.
LINGER = 0.25
# Without the listener's descriptor, a realtime wait polls this often (fraction of T).
POLL = 0.05
# Realtime: a reading published more than this fraction of T after its boundary is late.
LATE = 0.1
# --check-timeseries: the open-loop replay must stay this close (rad or m)
# over its first REPLAY_HORIZON s.
REPLAY_HORIZON, REPLAY_TOLERANCE = 0.5, 1e-9
# Fixture deviations above this fail --check-fixture (relative to each quantity's largest entry).
FIXTURE_TOLERANCE = 1e-6
INTEGRATORS = {
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
# The MuJoCo compiler options the dynamics depend on, set explicitly (not
# left to the defaults of a MuJoCo version): links joined by fixed joints
# fused into one body (inertia combined exactly), inertia only from the
# URDF's <inertial> (there is no geometry left to compute it from), no
# bounds or balancing applied to it.
COMPILER = {
    "fusestatic": "true",
    "discardvisual": "true",
    "inertiafromgeom": "false",
    "balanceinertia": "false",
    "boundmass": "0",
    "boundinertia": "0",
}


def fail(message, code=EXIT_USAGE):
    print(f"{ME}: {message}", file=sys.stderr, flush=True)
    sys.exit(code)


# ---------------------------------------------------------------------------
# The model


def prepare_urdf(path, chain):
    """The URDF's text for MuJoCo: no visual or collision elements, every
    movable joint not in `chain` fixed (at 0), MuJoCo's compiler options set.
    Exits (2) naming a chain joint that is missing or not movable."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        fail(f"cannot read the URDF {path}: {e}")
    if root.tag != "robot":
        fail(f"{path} is not a URDF (its root element is <{root.tag}>, not <robot>)")
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name in chain:
        if name not in joints:
            movable = [n for n, j in joints.items() if j.get("type") != "fixed"]
            fail(f"{path} has no joint {name!r} (its movable joints: {', '.join(movable)})")
        if joints[name].get("type") not in ("revolute", "continuous", "prismatic"):
            fail(f"{path}: joint {name!r} is {joints[name].get('type')}, not revolute, continuous or prismatic")
    for name, j in joints.items():
        if name not in chain and j.get("type") != "fixed":
            j.set("type", "fixed")
            for tag in ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"):
                for e in j.findall(tag):
                    j.remove(e)
    # A <mimic> on a chain joint would couple it to a joint now fixed.
    for name in chain:
        for e in joints[name].findall("mimic"):
            joints[name].remove(e)
    ext = root.find("mujoco")
    if ext is None:
        ext = ET.SubElement(root, "mujoco")
    compiler = ext.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(ext, "compiler")
    for k, v in COMPILER.items():
        compiler.set(k, v)
    return ET.tostring(root, encoding="unicode")


def overlay_warning(urdf):
    """The project reads rotor inertia, friction and gravity also from an
    overlay beside the URDF (services/config/src/urdf.rs); this plant does
    not: say so if one would change the dynamics."""
    path = os.path.splitext(urdf)[0] + ".overlay.toml"
    try:
        with open(path, "rb") as f:
            o = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError):
        return
    keys = {"armature", "viscous", "coulomb", "coulomb_eps"}
    used = sorted({k for j in o.get("joint", {}).values() for k in j if k in keys})
    if "gravity" in o:
        used.append("gravity")
    if used:
        print(f"{ME}: warning: {path} sets {', '.join(used)}; this plant uses the URDF's dynamics only", file=sys.stderr)


class Arm:
    """The MuJoCo model of the chain and the buffers one period uses."""

    def __init__(self, urdf, chain, period, substeps, integrator):
        text = prepare_urdf(urdf, chain)
        try:
            m = mujoco.MjModel.from_xml_string(text)
        except Exception as e:  # MuJoCo's compiler errors are plain ValueErrors
            fail(f"MuJoCo cannot load {urdf}: {e}")
        if m.nv != len(chain):
            names = [m.joint(i).name for i in range(m.njnt)]
            fail(f"MuJoCo made {m.nv} degrees of freedom of {urdf}, not the chain's {len(chain)} (joints {names})")
        m.opt.timestep = period / substeps
        m.opt.integrator = integrator
        m.opt.gravity[:] = (0.0, 0.0, -9.81)
        m.opt.disableflags |= (
            mujoco.mjtDisableBit.mjDSBL_CONTACT
            | mujoco.mjtDisableBit.mjDSBL_LIMIT
            # A non-finite state is this plant's fault to report, not
            # MuJoCo's to hide by resetting the simulation.
            | mujoco.mjtDisableBit.mjDSBL_AUTORESET
        )
        self.m, self.d = m, mujoco.MjData(m)
        self.n = len(chain)
        self.chain = list(chain)
        self.substeps = substeps
        self.qadr = np.array([m.joint(name).qposadr[0] for name in chain])
        self.dadr = np.array([m.joint(name).dofadr[0] for name in chain])
        # The chain in MuJoCo's own order (the usual case): slices, no index arrays.
        self.in_order = list(self.qadr) == list(range(self.n)) and list(self.dadr) == list(range(self.n))

    def start(self, q0):
        mujoco.mj_resetData(self.m, self.d)
        self.d.qpos[self.qadr] = q0
        self.d.qvel[:] = 0.0
        self.d.qfrc_applied[:] = 0.0
        mujoco.mj_forward(self.m, self.d)

    def bad_joint(self):
        """After a step: None if MuJoCo's state is finite (and it raised no
        bad-acceleration warning), else the 1-based chain joint whose q or dq
        is not (0: the warning only)."""
        d = self.d
        if math.isfinite(d.qpos.sum()) and math.isfinite(d.qvel.sum()) and not d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            return None
        for j in range(self.n):
            if not (math.isfinite(d.qpos[self.qadr[j]]) and math.isfinite(d.qvel[self.dadr[j]])):
                return j + 1
        return 0


# ---------------------------------------------------------------------------
# --check-fixture


def check_fixture(a):
    """Compare MuJoCo's gravity torque (qfrc_bias at dq = 0), mass matrix
    (mj_fullM) and inverse dynamics (mj_rne: M ddq + C dq + g) with a
    fixture of Pinocchio's (tests' `pinocchio-urdf.json`: arms, each with
    its joints and cases of q, dq, ddq, tau, M, g)."""
    try:
        with open(a.check_fixture) as f:
            fx = json.load(f)
    except (OSError, ValueError) as e:
        fail(f"cannot read the fixture {a.check_fixture}: {e}")
    arms = fx.get("arms", {})
    if a.joints:
        chain = a.joints.split(",")
        picked = [k for k, v in arms.items() if v.get("joints") == chain]
        if not picked:
            fail(f"{a.check_fixture} has no arm with the joints {chain} (its arms: {', '.join(arms)})")
    else:
        base = os.path.basename(a.urdf)
        picked = [k for k, v in arms.items() if os.path.basename(v.get("urdf", "")) == base]
        if len(picked) != 1:
            fail(f"{a.check_fixture}: no single arm whose URDF is named {base} (its arms: {', '.join(arms)}); give --joints")
    name = picked[0]
    arm = arms[name]
    chain = arm["joints"]
    model = Arm(a.urdf, chain, 1e-3, 1, INTEGRATORS["rk4"])
    m, d, dadr, qadr = model.m, model.d, model.dadr, model.qadr
    worst = {"g": 0.0, "M": 0.0, "tau": 0.0}
    full = np.zeros((m.nv, m.nv))
    tau = np.zeros(m.nv)
    for c in arm["cases"]:
        mujoco.mj_resetData(m, d)
        d.qpos[qadr] = c["q"]
        mujoco.mj_forward(m, d)
        g = d.qfrc_bias[dadr].copy()
        mujoco.mj_fullM(m, d, full)
        M = full[np.ix_(dadr, dadr)]
        d.qvel[dadr] = c["dq"]
        mujoco.mj_forward(m, d)
        d.qacc[:] = 0.0
        d.qacc[dadr] = c["ddq"]
        mujoco.mj_rne(m, d, 1, tau)
        for key, mine in (("g", g), ("M", M), ("tau", tau[dadr])):
            ref = np.array(c[key])
            dev = float(np.abs(mine - ref).max() / max(np.abs(ref).max(), 1e-300))
            worst[key] = max(worst[key], dev)
    dev = max(worst.values())
    report = {
        "arm": name,
        "urdf": a.urdf,
        "cases": len(arm["cases"]),
        "relative_deviation": worst,
        "max": dev,
        "tolerance": FIXTURE_TOLERANCE,
        "mujoco": mujoco.__version__,
    }
    print(json.dumps(report))
    return 0 if dev <= FIXTURE_TOLERANCE else 1


def check_timeseries(a):
    """Replay the torques of a `neuromesh sim` run (its timeseries.csv: t,
    q<j>, u<j>) open loop from its first row (at rest), and compare q with
    the project's simulator period by period. Open loop, round-off grows
    with the arm's own instability, so only the first REPLAY_HORIZON s are
    held to REPLAY_TOLERANCE; later deviations are printed."""
    import csv

    if not a.joints:
        fail("--check-timeseries needs --joints (the launch file's chain)")
    chain = a.joints.split(",")
    try:
        with open(a.check_timeseries, newline="") as f:
            rows = list(csv.DictReader(f))
        t = np.array([float(r["t"]) for r in rows])
        Q = np.array([[float(r[f"q{j + 1}"]) for j in range(len(chain))] for r in rows])
        U = np.array([[float(r[f"u{j + 1}"]) for j in range(len(chain))] for r in rows])
    except (OSError, KeyError, ValueError) as e:
        fail(f"cannot read {a.check_timeseries} as a timeseries.csv of {len(chain)} joints: {e!r}")
    if len(rows) < 2:
        fail(f"{a.check_timeseries}: fewer than 2 rows")
    period = float(t[1] - t[0])
    arm = Arm(a.urdf, chain, period, a.substeps, INTEGRATORS[a.integrator])
    arm.start(Q[0])
    dev = np.zeros(len(rows) - 1)
    for k in range(len(rows) - 1):
        arm.d.qfrc_applied[arm.dadr] = U[k]
        mujoco.mj_step(arm.m, arm.d, arm.substeps)
        dev[k] = np.abs(arm.d.qpos[arm.qadr] - Q[k + 1]).max()
    held = int(round(REPLAY_HORIZON / period))
    within = float(dev[:held].max())
    report = {
        "timeseries": a.check_timeseries,
        "periods": len(dev),
        "period": period,
        f"max_dev_first_{REPLAY_HORIZON:g}_s": within,
        "max_dev_by_s": {f"{(k + 1) * period:g}": float(dev[: k + 1].max()) for k in range(len(dev)) if (k + 1) % int(round(1 / period)) == 0},
        "tolerance": REPLAY_TOLERANCE,
    }
    print(json.dumps(report))
    return 0 if within <= REPLAY_TOLERANCE else 1


# ---------------------------------------------------------------------------
# The mesh side


class Stop(Exception):
    """The loop ends: `code` is the exit code, `why` goes to stderr."""

    def __init__(self, code, why):
        super().__init__(why)
        self.code, self.why = code, why


def listener_with_fd(builder):
    """A listener from `builder`, and the descriptor it sleeps on (None if
    not found). iceoryx2's Python package does not hand the descriptor out
    (the crate does: ipc_types::mesh::listener_fd); it is the one socket the
    creation opened. Only polled here: never read or closed."""

    def sockets():
        out = set()
        for name in os.listdir("/proc/self/fd"):
            try:
                if os.readlink(f"/proc/self/fd/{name}").startswith("socket:"):
                    out.add(int(name))
            except OSError:
                pass  # the listing's own descriptor, closed by now
        return out

    before = sockets()
    listener = builder.create()
    new = sockets() - before
    return listener, (new.pop() if len(new) == 1 else None)


class Link:
    """The plant's ports on the mesh, the reading it sends and the torques it last took."""

    def __init__(self, iox2, mesh, n, period, timeout, signalled):
        self.iox2 = iox2
        deadline = time.monotonic() + timeout
        path = nm.config_path(mesh)
        while not os.path.exists(path):
            self._wait_or_give_up(deadline, signalled, f"no mesh named {mesh!r} ({path} is missing)")
        self.node = nm.open_mesh(mesh, iox2, node_name="external-plant", signals=False)

        def pubsub(path, t):
            name = iox2.ServiceName.new(nm.service_name(mesh, path))
            return (
                self.node.service_builder(name)
                .publish_subscribe(t)
                .max_publishers(2)
                .max_subscribers(2)
                .subscriber_max_buffer_size(16)
                .history_size(1)
                .enable_safe_overflow(True)
                .open()
            )

        def event(path):
            return self.node.service_builder(iox2.ServiceName.new(nm.service_name(mesh, path))).event().open()

        opened, why = {}, ""
        for key, make in (
            ("reading", lambda: pubsub("plant/reading", nm.PlantReading)),
            ("torques", lambda: pubsub("plant/torques", nm.PlantTorques)),
            ("reading_event", lambda: event("plant/reading-event")),
            ("torques_event", lambda: event("plant/torques-event")),
        ):
            while key not in opened:
                try:
                    opened[key] = make()
                except (iox2.PublishSubscribeOpenError, iox2.EventOpenError) as e:
                    why = f"{key.replace('_', '-')}: {e!r}"
                    self._wait_or_give_up(deadline, signalled, f"the gateway's services are not there (last: {why})")
        self.sub = opened["torques"].subscriber_builder().buffer_size(16).create()
        self.listener, self.fd = listener_with_fd(opened["torques_event"].listener_builder())
        self.pub = opened["reading"].publisher_builder().create()
        self.notifier = opened["reading_event"].notifier_builder().create()
        self.reading = nm.PlantReading()
        self.reading.joints = n
        self.reading.applied = nm.NONE_APPLIED
        for j in range(nm.MAX_JOINTS):
            self.reading.q[j] = 0.0
            self.reading.dq[j] = math.nan
            self.reading.current[j] = math.nan
        self.torques = nm.PlantTorques()
        self._size = ctypes.sizeof(nm.PlantTorques)
        self._into = ctypes.addressof(self.torques)
        self._wait = iox2.Duration.from_secs_f64(MAX_WAIT)
        self._wait_error = iox2.ListenerWaitError
        self._fds = [self.fd] if self.fd is not None else []
        self.period = period
        if self.fd is None:
            print(f"{ME}: warning: the torques listener's descriptor was not found; polling every {POLL:.0%} of T", file=sys.stderr)

    @staticmethod
    def _wait_or_give_up(deadline, signalled, why):
        if signalled[0]:
            raise Stop(128 + signalled[0], f"{signal.Signals(signalled[0]).name} before the mesh was joined")
        if time.monotonic() > deadline:
            raise Stop(EXIT_SILENT, f"{why}; gave up (--startup-timeout)")
        time.sleep(0.05)

    def send(self):
        self.pub.send_copy(self.reading)
        self.notifier.notify()

    def take(self):
        """The next torques into self.torques: True, or False if none are waiting."""
        sample = self.sub.receive()
        if sample is None:
            return False
        ctypes.memmove(self._into, sample.payload_ptr, self._size)
        sample.delete()
        return True

    def wait(self, seconds=MAX_WAIT):
        """Sleep until torques are notified, or `seconds` (at most MAX_WAIT) pass."""
        seconds = min(seconds, MAX_WAIT)
        if seconds <= 0:
            return
        if self.fd is not None:
            # select() keeps a timeout to the microsecond; the listener's own
            # timed_wait rounds it up to 8-12 ms (measured, iceoryx2 0.10),
            # several periods at 1 kHz.
            if select.select(self._fds, (), (), seconds)[0]:
                self.listener.try_wait()  # consume the notification (else select stays ready)
        elif seconds >= MAX_WAIT:
            try:
                self.listener.timed_wait(self._wait)
            except self._wait_error:
                pass  # interrupted by a signal: the caller looks at the flag
        else:
            time.sleep(min(seconds, POLL * self.period))


class Loop:
    """State and steps shared by both clocks."""

    def __init__(self, a, arm, link, signalled):
        self.a, self.arm, self.link, self.signalled = a, arm, link, signalled
        self.T = a.period
        self.n = arm.n
        r = link.reading
        # numpy views of the reading's and the torques' arrays (no copies per period)
        self.rq = np.ctypeslib.as_array(r.q)[: self.n]
        self.rdq = np.ctypeslib.as_array(r.dq)[: self.n]
        self.measure_dq = a.velocity == "measured"
        self.u = np.ctypeslib.as_array(link.torques.u)[: self.n]
        self.held = np.zeros(self.n)  # the torques being applied
        self.held_seq = nm.NONE_APPLIED
        self.seq = 0
        self.first_torques = None  # monotonic time the first torques came
        self.last_torques = None

    def load_reading(self, seq):
        """The reading for `seq` from MuJoCo's state (after a step, or at the start)."""
        r, d, arm = self.link.reading, self.arm.d, self.arm
        r.seq = seq
        r.time = seq * self.T
        r.applied = self.held_seq
        if arm.in_order:
            self.rq[:] = d.qpos[: self.n]
            if self.measure_dq:
                self.rdq[:] = d.qvel[: self.n]
        else:
            self.rq[:] = d.qpos[arm.qadr]
            if self.measure_dq:
                self.rdq[:] = d.qvel[arm.dadr]

    def step(self, periods=1):
        """`periods` periods with the held torques; a Stop on a non-finite state."""
        arm = self.arm
        if arm.in_order:
            arm.d.qfrc_applied[: self.n] = self.held
        else:
            arm.d.qfrc_applied[arm.dadr] = self.held
        mujoco.mj_step(arm.m, arm.d, arm.substeps * periods)
        bad = arm.bad_joint()
        if bad is not None:
            what = f"joint {bad} ({arm.chain[bad - 1]})" if bad else "the arm"
            raise self.fault(
                nm.FAULT_INTEGRATION,
                bad,
                f"{ME}: MuJoCo's integration failed after t = {self.link.reading.time:.3f} s: {what} not finite "
                f"(torques {', '.join(f'{x:.4g}' for x in self.held)})",
            )

    def accept(self):
        """The torques just taken (self.link.torques): a Stop for STOP or a
        non-finite torque; else True (the caller decides whether to apply them)."""
        t = self.link.torques
        if t.flags & nm.TORQUE_STOP:
            raise self.stopped(0, "stopped by the gateway (STOP)")
        if t.joints != self.n:
            raise self.fault(
                nm.FAULT_PROTOCOL, 0, f"{ME}: torques for {t.joints} joints; this plant has {self.n} ({','.join(self.arm.chain)})"
            )
        if not math.isfinite(self.u.sum()):
            for j in range(self.n):
                if not math.isfinite(self.u[j]):
                    raise self.fault(
                        nm.FAULT_NON_FINITE_COMMAND,
                        j + 1,
                        f"{ME}: joint {j + 1} ({self.arm.chain[j]}): torque {self.u[j]} refused (not finite); motors stopped",
                    )
        now = time.monotonic()
        if self.first_torques is None:
            self.first_torques = now
        self.last_torques = now
        return True

    def hold_taken(self):
        self.held[:] = self.u
        self.held_seq = self.link.torques.seq

    def final(self, flags, code=0, joint=0, message=""):
        """Publish the last reading: the state as it is, the next seq, `flags`."""
        r = self.link.reading
        r.seq = self.seq + 1
        r.time = r.seq * self.T
        r.flags = flags
        r.fault_code = code
        r.fault_joint = joint
        nm.set_text(r.message, message)
        try:
            self.link.send()
        except Exception as e:  # the gateway may be gone: say so, exit as planned
            print(f"{ME}: could not publish the last reading: {e!r}", file=sys.stderr)
            return
        if code != nm.FAULT_SILENT:
            time.sleep(LINGER)

    def stopped(self, code, why):
        self.final(nm.READING_STOPPED)
        return Stop(code, why)

    def fault(self, code, joint, message):
        self.final(nm.READING_STOPPED | nm.READING_FAULT, code, joint, message)
        return Stop(EXIT_SILENT if code == nm.FAULT_SILENT else EXIT_FAULT, message)

    def check_signal(self):
        if self.signalled[0]:
            s = signal.Signals(self.signalled[0])
            raise self.stopped(128 + s.value, f"{s.name}: stopped")

    def check_silence(self, now):
        if self.first_torques is None:
            if now - self.started > self.a.startup_timeout:
                raise self.fault(
                    nm.FAULT_SILENT, 0, f"{ME}: no torques within {self.a.startup_timeout:g} s of the first reading (--startup-timeout)"
                )
        elif now - self.last_torques > self.silence:
            raise self.fault(nm.FAULT_SILENT, 0, f"{ME}: no torques for {self.silence:g} s: the gateway is gone (--silence)")

    # -- lockstep ----------------------------------------------------------

    def lockstep(self):
        self.silence = self.a.silence if self.a.silence is not None else 5.0
        link = self.link
        self.load_reading(0)
        link.send()
        self.started = sent = time.monotonic()
        while True:
            if link.take():
                if link.torques.flags & nm.TORQUE_STOP or link.torques.seq == self.seq:
                    self.accept()
                    self.hold_taken()
                    self.step()
                    self.seq += 1
                    self.load_reading(self.seq)
                    link.send()
                continue
            self.check_signal()
            now = time.monotonic()
            self.check_silence(now)
            if self.first_torques is None and now - sent >= REPUBLISH:
                link.send()
                sent = now
            link.wait()

    # -- realtime ----------------------------------------------------------

    def realtime(self):
        self.silence = self.a.silence if self.a.silence is not None else 0.5
        link, T = self.link, self.T
        self.load_reading(0)
        # How late each reading went out after its boundary, in bins of 1 % of
        # T (the last: 400 % and more); late: more than LATE of T.
        bins = np.zeros(401, dtype=np.int64)
        late_bin = int(LATE * 100)
        skipped = 0
        worst = 0.0
        monotonic, sleep = time.monotonic, time.sleep
        spin = self.a.spin * 1e-6
        # The loop allocates little, and nothing that forms cycles: no
        # collector pauses in it.
        gc.collect()
        gc.disable()
        self.started = start = monotonic()
        k = 0
        self.stats = (k, skipped, worst, bins, late_bin)
        while True:
            t_k = start + k * T
            now = monotonic()
            if now < t_k - spin:
                sleep(t_k - spin - now)
            while monotonic() < t_k:
                pass
            self.seq = k
            self.load_reading(k)
            link.pub.send_copy(link.reading)
            # (before the notify: the gateway it wakes may run first on this CPU)
            lag = monotonic() - t_k
            link.notifier.notify()
            bins[min(int(lag / T * 100), 400)] += 1
            if lag > worst:
                worst = lag
            answered = False
            deadline = t_k + ANSWER_BY * T
            while True:
                while link.take():
                    self.accept()
                    if self.link.torques.seq <= k:
                        self.hold_taken()
                        answered = self.link.torques.seq == k
                if answered:
                    break
                now = monotonic()
                if now >= deadline:
                    break
                link.wait(deadline - now)
            self.check_signal()
            self.check_silence(monotonic())
            braked = self.first_torques is None
            if not braked:
                self.step()
            now = monotonic()
            nxt = k + 1
            if now > start + nxt * T:
                behind = int((now - start) / T)  # the boundary last passed
                if behind > nxt:
                    # Boundaries nxt..behind-1 passed while this period ran:
                    # the arm moved on through them (the torques held).
                    if not braked:
                        self.step(behind - nxt)
                    skipped += behind - nxt
                    nxt = behind
            k = nxt
            self.stats = (k, skipped, worst, bins, late_bin)

    def report(self):
        if getattr(self, "stats", None) is None:
            return
        k, skipped, worst, bins, late_bin = self.stats
        total = int(bins.sum())
        cum = np.cumsum(bins)
        median, p99 = (int(np.searchsorted(cum, f * total)) + 1 for f in (0.5, 0.99))
        late = int(bins[late_bin:].sum())
        print(
            f"{ME}: realtime: {k} periods of {self.T * 1e3:g} ms: {late} readings late (published more than "
            f"{LATE:.0%} of T after their boundary), {skipped} boundaries skipped (no reading: the plant was "
            f"a whole period late); each reading published within {median} % of T of its boundary "
            f"(median), {p99} % (p99), worst {worst * 1e6:.0f} us",
            file=sys.stderr,
        )


# ---------------------------------------------------------------------------


def realtime_knobs(priority):
    """Sleep to the microsecond (timer slack 1 ns instead of 50 us), and
    SCHED_FIFO at `priority` if asked (a warning where not permitted)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_TIMERSLACK = 29
        libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(1), ctypes.c_ulong(0), ctypes.c_ulong(0), ctypes.c_ulong(0))
    except (OSError, AttributeError):
        pass
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, ValueError) as e:
            print(f"{ME}: cannot run at SCHED_FIFO priority {priority} ({e}); running at normal priority", file=sys.stderr)


def floats(text, what):
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        fail(f"--{what}: not a comma-separated list of numbers: {text!r}")


def main():
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--urdf", required=True, metavar="PATH", help="the arm's URDF (relative to the current directory: the launch file's)")
    p.add_argument("--substeps", type=int, default=4, metavar="N", help="MuJoCo steps per period (timestep T/N; default 4)")
    p.add_argument("--integrator", choices=sorted(INTEGRATORS), default="rk4", help="MuJoCo's integrator (default rk4)")
    p.add_argument(
        "--velocity",
        choices=("measured", "none"),
        default="measured",
        help="measured: dq is MuJoCo's qvel (default); none: no velocity sensor, dq NaN, and the gateway "
        "differentiates q (as the project's simulated encoder does: the two meshes then match)",
    )
    p.add_argument(
        "--startup-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="how long to wait for the gateway's services and then for its first torques, s (default 30)",
    )
    p.add_argument(
        "--silence",
        type=float,
        default=None,
        metavar="S",
        help="no torques this long after the first ones: the gateway is gone, s (default 5 lockstep, 0.5 realtime)",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="P",
        help="realtime: run under SCHED_FIFO at this priority, 1-99 (default 0: normal scheduling)",
    )
    p.add_argument(
        "--spin",
        type=float,
        default=0.0,
        metavar="US",
        help="realtime: sleep to this long before each boundary and spin the rest, us (default 0: sleep to it)",
    )
    p.add_argument("--check-fixture", metavar="FILE", help="compare the dynamics with a Pinocchio fixture and exit (no mesh)")
    p.add_argument(
        "--check-timeseries",
        metavar="CSV",
        help="replay the torques of a `neuromesh sim` timeseries.csv and compare q with the project's simulator, then exit (no mesh; needs --joints)",
    )
    g = p.add_argument_group("given by the launcher")
    g.add_argument("--mesh", metavar="NAME", help="the mesh's name")
    g.add_argument("--period", type=float, metavar="T", help="the plant period T, s")
    g.add_argument("--clock", choices=("lockstep", "realtime"), help="who paces the mesh")
    g.add_argument("--joints", metavar="NAME,...", help="the chain's URDF joint names, root first, comma-separated")
    g.add_argument("--q0", metavar="Q,...", help="the start positions, comma-separated (rad, m for a prismatic joint)")
    a = p.parse_args()

    if a.check_fixture:
        return check_fixture(a)
    if a.check_timeseries:
        return check_timeseries(a)
    missing = [f"--{k.replace('_', '-')}" for k in ("mesh", "period", "clock", "joints", "q0") if getattr(a, k) is None]
    if missing:
        p.error(f"{', '.join(missing)} required (the launcher gives them) unless --check-fixture or --check-timeseries")
    chain = a.joints.split(",")
    q0 = floats(a.q0, "q0")
    if not 0 < len(chain) <= nm.MAX_JOINTS:
        fail(f"--joints: 1 to {nm.MAX_JOINTS} joints, got {len(chain)}")
    if len(q0) != len(chain):
        fail(f"--q0 has {len(q0)} values for {len(chain)} joints")
    if not (a.period > 0 and math.isfinite(a.period)) or a.substeps < 1:
        fail("--period must be > 0 and --substeps >= 1")

    signalled = [0]

    def on_signal(signum, _frame):
        signalled[0] = signum

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    try:
        import iceoryx2 as iox2
    except ImportError:
        fail("needs iceoryx2's Python package: pip install iceoryx2==0.10.0")
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)

    overlay_warning(a.urdf)
    arm = Arm(a.urdf, chain, a.period, a.substeps, INTEGRATORS[a.integrator])
    arm.start(q0)

    if a.clock == "realtime":
        realtime_knobs(a.rt_priority)

    loop = None
    try:
        link = Link(iox2, a.mesh, len(chain), a.period, a.startup_timeout, signalled)
        loop = Loop(a, arm, link, signalled)
        print(
            f"{ME}: {a.urdf}: {len(chain)} joints ({','.join(chain)}), T = {a.period:g} s, "
            f"{a.substeps} {a.integrator} steps, {a.clock}; on mesh {a.mesh}",
            file=sys.stderr,
            flush=True,
        )
        loop.lockstep() if a.clock == "lockstep" else loop.realtime()
    except Stop as s:
        if loop is not None:
            loop.report()
        print(s.why if s.why.startswith(f"{ME}:") else f"{ME}: {s.why}", file=sys.stderr, flush=True)
        return s.code
    except Exception as e:
        if loop is None:
            raise
        # Unforeseen (an iceoryx2 error on the tick path…): tell the gateway
        # why the plant stopped, then the traceback for whoever debugs it.
        loop.report()
        loop.fault(nm.FAULT_OTHER, 0, f"{ME}: stopped on {type(e).__name__}: {e}")
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
