"""ctypes mirrors of the neuromesh payloads a Python script needs, and the
way into a running mesh with iceoryx2's Python package (PyPI ``iceoryx2``,
the version of the crate: 0.10.0).

The layouts are ``ipc-types/src/payloads.rs``'s (and, for an outside
plant, ``ipc-types/src/plant.rs``'s), field for field; the type
names are the ones iceoryx2 checks when a port connects. A test
(``tests/system_python.rs``) compares sizes, offsets and names with the Rust
types, so a change there that is not made here fails CI.

    python3 neuromesh_ipc.py --layout     # the layouts as JSON (what the test reads)
"""

import ctypes
import json
import os
import sys
import tempfile
import time

MAX_JOINTS = 8
MAX_PROCESSES = MAX_JOINTS + 4
MOTION_PATH_LEN = 512
TUNE_KEY_LEN = 16
PLANT_MESSAGE_LEN = 160

# ctl_command
STATUS, KILL, RESTART, STOP, MOVE, FOLLOW, HOLD = 1, 2, 3, 4, 5, 6, 7
# joint_mode
CONTROLLER, FALLBACK, HANDOVER, LIMIT = 0, 1, 2, 3
# state_flags
LAST_TICK = 1 << 0
# setpoint_flags (Setpoint.flags)
SETPOINT_END = 1 << 0
# ipc_types::mesh: reference/setpoints' buffer and publishers
SETPOINT_BUFFER, SETPOINT_CLIENTS = 64, 4
# plant::reading_flags (PlantReading.flags)
READING_STOPPED, READING_FAULT = 1 << 0, 1 << 1
# plant::torque_flags (PlantTorques.flags)
TORQUE_STOP = 1 << 0
# plant::NONE_APPLIED (PlantReading.applied before any torque was applied)
NONE_APPLIED = 2**64 - 1
# plant_fault (PlantReading.fault_code)
FAULT_INTEGRATION, FAULT_NON_FINITE_COMMAND, FAULT_SILENT, FAULT_PROTOCOL, FAULT_OTHER = 1, 7, 8, 9, 10

F64s = ctypes.c_double * MAX_JOINTS
U32s = ctypes.c_uint32 * MAX_JOINTS


class PlantState(ctypes.Structure):
    """Gateway -> observers, once per tick (`plant/state`)."""

    _fields_ = [
        ("tick", ctypes.c_uint64),
        ("time", ctypes.c_double),
        ("round_trip_ns", ctypes.c_uint64),
        ("publish_late_ns", ctypes.c_uint64),
        ("wait_past_deadline_ns", ctypes.c_uint64),
        ("q", F64s),
        ("dq", F64s),
        ("q_meas", F64s),
        ("dq_meas", F64s),
        ("u", F64s),
        ("chi1", F64s),
        ("chi2", F64s),
        ("surface", F64s),
        ("ident_error", F64s),
        ("trace_p", F64s),
        ("weight_norm", F64s),
        ("current", F64s),
        ("misses", U32s),
        ("bad_replies", U32s),
        ("mode", ctypes.c_uint8 * MAX_JOINTS),
        ("status", ctypes.c_uint8 * MAX_JOINTS),
        ("joints", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.PlantState.v6"


class MotionRequest(ctypes.Structure):
    """A motion command (inside CtlRequest)."""

    _fields_ = [
        ("command", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("to", F64s),
        ("duration", ctypes.c_double),
        ("path", ctypes.c_uint8 * MOTION_PATH_LEN),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.MotionRequest.v1"


class TuneRequest(ctypes.Structure):
    """A gain change (inside CtlRequest; launcher -> controller on `joint/<i>/tune`)."""

    _fields_ = [
        ("value", ctypes.c_double),
        ("key", ctypes.c_uint8 * TUNE_KEY_LEN),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.TuneRequest.v1"


class CtlRequest(ctypes.Structure):
    """`neuromesh ctl` -> launcher (`mesh/control`)."""

    _fields_ = [
        ("command", ctypes.c_uint32),
        ("joint", ctypes.c_uint32),
        ("motion", MotionRequest),
        ("tune", TuneRequest),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.CtlRequest.v3"


class ProcessStatus(ctypes.Structure):
    """One process in a CtlResponse."""

    _fields_ = [
        ("name", ctypes.c_uint8 * 16),
        ("state", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("restarts", ctypes.c_uint32),
        ("joint", ctypes.c_uint32),
        ("fallback_ticks", ctypes.c_uint64),
        ("last_fault", ctypes.c_uint8 * 96),
        ("gains_state", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("gains", ctypes.c_uint8 * 96),
    ]


class MotionProgress(ctypes.Structure):
    """Where the last accepted motion command stands, in every CtlResponse."""

    _fields_ = [
        ("start_tick", ctypes.c_uint64),
        ("end_tick", ctypes.c_uint64),
        ("joints", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("q", ctypes.c_double * MAX_JOINTS),
        ("path_error", ctypes.c_double * MAX_JOINTS),
    ]


class CtlResponse(ctypes.Structure):
    """Launcher -> `neuromesh ctl`."""

    _fields_ = [
        ("ok", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("tick", ctypes.c_uint64),
        ("processes", ProcessStatus * MAX_PROCESSES),
        ("motion", MotionProgress),
        ("message", ctypes.c_uint8 * 320),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.CtlResponse.v4"


class PlantReading(ctypes.Structure):
    """An outside plant -> gateway, once per plant period (`plant/reading`)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("time", ctypes.c_double),
        ("applied", ctypes.c_uint64),
        ("q", F64s),
        ("dq", F64s),
        ("current", F64s),
        ("joints", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("fault_joint", ctypes.c_uint32),
        ("fault_code", ctypes.c_uint32),
        ("message", ctypes.c_uint8 * PLANT_MESSAGE_LEN),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.PlantReading.v1"


class PlantTorques(ctypes.Structure):
    """Gateway -> an outside plant, once per tick (`plant/torques`)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("u", F64s),
        ("joints", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.PlantTorques.v1"


class Setpoint(ctypes.Structure):
    """A streaming client -> the reference generator (`reference/setpoints`)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t", ctypes.c_double),
        ("count", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("q", F64s),
    ]

    @staticmethod
    def type_name():
        return "neuromesh.Setpoint.v1"


def text(buf):
    """The text of a NUL-padded byte buffer."""
    raw = bytes(buf)
    return raw.split(b"\0", 1)[0].decode("utf-8", "replace")


def set_text(buf, value):
    """Fill a NUL-padded byte buffer with `value` (UTF-8, cut on a character
    boundary to fit, as PlantReading::set_message does)."""
    raw = value.encode("utf-8")[: len(buf)].decode("utf-8", "ignore").encode("utf-8")
    ctypes.memset(buf, 0, len(buf))
    ctypes.memmove(buf, raw, len(raw))


def move_request(to, duration):
    """A CtlRequest for `ctl move --to ... --duration ...`."""
    if not 0 < len(to) <= MAX_JOINTS:
        raise ValueError(f"1 to {MAX_JOINTS} target positions, got {len(to)}")
    r = CtlRequest(command=MOVE)
    r.motion.command = MOVE
    r.motion.count = len(to)
    for j, q in enumerate(to):
        r.motion.to[j] = q
    r.motion.duration = duration
    return r


def iceoryx2():
    """iceoryx2's Python package, or an exit that says how to install it."""
    try:
        import iceoryx2 as iox2
    except ImportError:
        raise SystemExit("needs iceoryx2's Python package: pip install iceoryx2==0.10.0")
    return iox2


def service_name(mesh, path):
    """`neuromesh/<mesh>/<path>`, as ipc-types names every service."""
    return f"neuromesh/{mesh}/{path}"


def config_path(mesh):
    """The mesh's iceoryx2 config file (ipc_types::mesh::config_path)."""
    return os.path.join(tempfile.gettempdir(), f"neuromesh-{mesh}.iceoryx2.toml")


def open_mesh(mesh, iox2, node_name=None, signals=True):
    """A node on mesh `mesh`: its iceoryx2 config (global prefix
    `nm_<mesh>_`) is the file every process of the mesh loads; without it
    the services of the mesh are invisible. `node_name` names the node;
    `signals=False` leaves SIGINT/SIGTERM to the script (as the mesh's own
    processes do) instead of iceoryx2's handler."""
    path = config_path(mesh)
    if not os.path.exists(path):
        raise SystemExit(f"no mesh named {mesh!r} is running on this machine ({path} is missing)")
    file = iox2.FilePath.new(path)
    iox2.config.setup_global_config_from_file(file)
    builder = iox2.NodeBuilder.new().config(iox2.config.from_file(file))
    if node_name is not None:
        builder = builder.name(iox2.NodeName.new(node_name))
    if not signals:
        builder = builder.signal_handling_mode(iox2.SignalHandlingMode.Disabled)
    return builder.create(iox2.ServiceType.Ipc)


def control_client(node, mesh, iox2):
    """A client of the mesh's control service (`mesh/control`, what `neuromesh ctl` talks to)."""
    service = (
        node.service_builder(iox2.ServiceName.new(service_name(mesh, "mesh/control")))
        .request_response(CtlRequest, CtlResponse)
        .open()
    )
    return service.client_builder().create()


def setpoint_publisher(node, mesh, iox2):
    """A publisher on the mesh's `reference/setpoints` (what `neuromesh ctl
    stream` publishes on), with the QoS ipc-types opens it with, and a
    notifier of `plant/tick` that wakes the generator for each setpoint."""
    service = (
        node.service_builder(iox2.ServiceName.new(service_name(mesh, "reference/setpoints")))
        .publish_subscribe(Setpoint)
        .max_publishers(SETPOINT_CLIENTS)
        .max_subscribers(2)
        .subscriber_max_buffer_size(SETPOINT_BUFFER)
        .history_size(0)
        .enable_safe_overflow(True)
        .open()
    )
    tick = node.service_builder(iox2.ServiceName.new(service_name(mesh, "plant/tick"))).event().open()
    return service.publisher_builder().create(), tick.notifier_builder().create()


def ask(client, request, timeout):
    """Send `request` to the launcher (a `control_client`); its CtlResponse
    (a copy), or None after `timeout` s."""
    pending = client.send_copy(request)
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        response = pending.receive()
        if response is not None:
            r = CtlResponse.from_buffer_copy(response.payload().contents)
            response.delete()
            return r
        time.sleep(0.002)
    return None


def status_request():
    """A CtlRequest for `ctl status` (every answer carries the mesh's state)."""
    r = CtlRequest(command=STATUS)
    r.motion.command = STATUS
    return r


def layout():
    """Size, alignment, field offsets and type name of every mirrored payload."""
    out = {}
    mirrored = (PlantState, MotionRequest, TuneRequest, CtlRequest, ProcessStatus, MotionProgress, CtlResponse,
                PlantReading, PlantTorques, Setpoint)
    for cls in mirrored:
        out[cls.__name__] = {
            "size": ctypes.sizeof(cls),
            "align": ctypes.alignment(cls),
            "type_name": cls.type_name() if hasattr(cls, "type_name") else None,
            "offsets": {name: getattr(cls, name).offset for name, _ in cls._fields_},
        }
    return out


if __name__ == "__main__":
    if sys.argv[1:] == ["--layout"]:
        print(json.dumps(layout(), indent=1))
    else:
        print(__doc__)
