//! Joining a mesh and opening its services — the one place where each service's
//! QoS is decided, so every process asks for exactly the same settings.

use core::fmt::Debug;
use std::path::PathBuf;

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::names::{iceoryx2_prefix, service_name, valid_mesh_name, ServiceId};
use crate::payloads::*;

/// The iceoryx2 service flavour of the mesh: inter-process, shared memory.
pub type Ipc = ipc::Service;
/// An opened publish/subscribe service of the mesh.
pub type PubSub<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
/// An opened event service of the mesh.
pub type Event = event::PortFactory<Ipc>;

/// How many reference windows the generator keeps ahead of the plant.
pub const REFERENCE_LEAD: u64 = 256;
/// The generator tops the lead up this many windows at a time.
pub const REFERENCE_TOP_UP: u64 = 16;
/// Reference windows a controller takes from its queue per step at most.
pub const REFERENCES_PER_STEP: usize = 64;
/// In realtime, a motion command starts this many ticks after the plant's
/// latest tick k the generator has seen: the first window it changes is
/// k + 2's, whose last position x_d(k + 4) is the first changed. The
/// generator is woken for a command at any moment of tick k's period (the
/// launcher nudges it), so this leaves it at least one whole period to
/// send that window; k + 1's left it half of one on average, and 19 of 50
/// commands were late (docs/reference.md, "Revisable windows").
pub const REVISION_AHEAD: u64 = 3;
/// Ticks at least between the starts of two revisions: one revision's
/// windows (the whole lead) are all taken before the next comes, so a
/// controller's queue never overflows and loses one.
pub const REVISION_GAP: u64 = 8;
const _: () = assert!(
    REVISION_GAP * REFERENCES_PER_STEP as u64 >= REFERENCE_LEAD + REVISION_GAP * REFERENCE_TOP_UP,
    "a revision's windows must drain within REVISION_GAP steps"
);
/// Subscriber buffer (and history) of a joint's reference service: room for the lead twice.
pub const REFERENCE_BUFFER: usize = 2 * REFERENCE_LEAD as usize;
/// Subscriber buffer of `plant/state`: ticks an observer may fall behind before losing any
/// (at 1 kHz 4 s; in lockstep, at ~20,000 ticks/s, 0.2 s).
/// Observers check tick continuity and report gaps; nothing is dropped silently.
/// iceoryx2 sizes the gateway's segment for every observer's buffer full at
/// once: 4096 × [`PLANT_STATE_OBSERVERS`] samples of 760 bytes, 19 MB (8192 × 8
/// was 50 MB, most of a container's 64 MB /dev/shm; docs/ARCHITECTURE.md).
pub const PLANT_STATE_BUFFER: usize = 4096;
/// Subscribers `plant/state` admits at once: the launcher, the reference
/// generator, the logger, and three more observers (a Python client…).
pub const PLANT_STATE_OBSERVERS: usize = 6;
/// Subscriber buffer of `reference/setpoints`.
pub const SETPOINT_BUFFER: usize = 64;
/// Streaming clients `reference/setpoints` admits at once.
pub const SETPOINT_CLIENTS: usize = 4;
/// Subscriber buffer of `reference/applied`: the generator applies at most
/// one setpoint every [`REVISION_GAP`] ticks, the launcher looks every 16.
pub const APPLIED_BUFFER: usize = 64;
/// Subscribers `reference/applied` admits: the launcher and one observer.
pub const APPLIED_OBSERVERS: usize = 2;
/// Nodes allowed per service: the launcher, gateway, reference, up to MAX_JOINTS
/// controllers (plus a restarted one each), observers.
const MAX_NODES: usize = 4 * MAX_JOINTS + 8;
/// Publishers and subscribers each of a joint's own services (see `Mesh::joint_pubsub`).
const JOINT_SERVICE_PORTS: usize = 4;

/// A service could not be opened, or the mesh could not be joined.
#[derive(Debug)]
pub struct MeshError {
    /// What was being opened: a service name or "node".
    pub what: String,
    /// The iceoryx2 error, as text.
    pub detail: String,
}

impl core::fmt::Display for MeshError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "iceoryx2: cannot open {}: {}", self.what, self.detail)
    }
}

impl std::error::Error for MeshError {}

fn err(what: impl Into<String>, detail: impl Debug) -> MeshError {
    MeshError { what: what.into(), detail: format!("{detail:?}") }
}

/// Bytes per sample beyond its payload in a publisher's data segment
/// (iceoryx2's header and alignment; calibrated against the measured
/// footprint, docs/ARCHITECTURE.md "Shared memory").
const SAMPLE_OVERHEAD: usize = 64;
/// What a mesh's services take beyond the publishers' data segments: their
/// management segments, connections and event files (measured, with room).
const SERVICES_OVERHEAD: u64 = 2 << 20;
/// A publisher's loans at once and a subscriber's borrowed samples (iceoryx2's defaults).
const LOANS: usize = 2;

/// The data segment iceoryx2 makes for one publisher of a service: room for
/// every subscriber's buffer full, its borrowed samples, the history and the
/// publisher's loans, of `T` each.
fn segment<T>(subscribers: usize, buffer: usize, history: usize) -> u64 {
    ((subscribers * (buffer + LOANS) + history + LOANS) * (core::mem::size_of::<T>() + SAMPLE_OVERHEAD)) as u64
}

/// The shared memory a mesh of `joints` joints takes under /dev/shm at most,
/// bytes: the gateway's `plant/state` segment (most of it), per joint its
/// state, reference and command segments, one `mesh/events` and `mesh/ready`
/// publisher per process, and the services' own files. Checked against the
/// measured footprint by tests/system_shm.rs.
pub fn shm_footprint(joints: usize) -> u64 {
    let plant = segment::<PlantState>(PLANT_STATE_OBSERVERS, PLANT_STATE_BUFFER, 1);
    let joint = segment::<JointState>(JOINT_SERVICE_PORTS, 1, 1)
        + segment::<ReferenceWindow>(JOINT_SERVICE_PORTS, REFERENCE_BUFFER, REFERENCE_BUFFER)
        + segment::<JointCommand>(JOINT_SERVICE_PORTS, 4, 0);
    // Every process publishes events and announces itself: the joints, the
    // gateway, the reference generator, the launcher, a logger.
    let processes = (joints + 4) as u64;
    let per_process = segment::<MeshEvent>(8, 256, 0) + segment::<Ready>(8, 4 * MAX_JOINTS, 4 * MAX_JOINTS);
    // The reference generator's `reference/applied` publisher.
    let applied = segment::<SetpointApplied>(APPLIED_OBSERVERS, APPLIED_BUFFER, 0);
    plant + joints as u64 * joint + processes * per_process + applied + SERVICES_OVERHEAD
}

/// The shared-memory file of a mesh's futex wake-up (`run.wakeup = "futex"`):
/// under /dev/shm with the mesh's prefix, so it is removed with its files.
pub fn tick_signal_path(mesh: &str) -> PathBuf {
    PathBuf::from("/dev/shm").join(format!("{}tick_signal", crate::names::iceoryx2_prefix(mesh)))
}

/// Path of the iceoryx2 configuration file of `mesh` (one per mesh, in the temp dir).
pub fn config_path(mesh: &str) -> PathBuf {
    std::env::temp_dir().join(format!("neuromesh-{mesh}.iceoryx2.toml"))
}

/// Load the mesh's iceoryx2 configuration as the process-global one.
///
/// Every process of a mesh calls this first thing, with the mesh name it got on
/// its command line: the file sets `global.prefix` to [`iceoryx2_prefix`], so
/// service discovery *and* dead-node cleanup use the mesh's prefix (a prefix set
/// only on a node's config is not seen by cleanup). The file is written with an
/// atomic rename, so concurrent writers never expose a partial file.
pub fn setup_config(mesh: &str) -> Result<&'static Config, MeshError> {
    if !valid_mesh_name(mesh) {
        return Err(err("config", format!("invalid mesh name {mesh:?} (1-48 of A-Z a-z 0-9 _ -)")));
    }
    let path = config_path(mesh);
    let body = format!("[global]\nprefix = \"{}\"\n", iceoryx2_prefix(mesh));
    // A name of this call's own: two threads of one process (the bridge's
    // two sides) joining at once shared the pid's, and the second rename
    // found the file gone ("cannot open …: NotFound"; once in a cold run).
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_extension(format!("{}.{call}.tmp", std::process::id()));
    std::fs::write(&tmp, body)
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|e| err(path.display().to_string(), e))?;
    let file = FilePath::new(path.to_string_lossy().as_bytes()).map_err(|e| err(path.display().to_string(), e))?;
    let cfg = Config::setup_global_config_from_file(&file).map_err(|e| err(path.display().to_string(), e))?;
    let want = iceoryx2_prefix(mesh);
    if cfg.global.prefix.to_string() != want {
        return Err(err("config", format!("global config already set with prefix {}", cfg.global.prefix)));
    }
    Ok(cfg)
}

/// One process's membership in a mesh: its iceoryx2 node and the mesh name.
pub struct Mesh {
    node: Node<Ipc>,
    name: String,
}

impl Mesh {
    /// Join mesh `mesh` as node `node_name` (e.g. "joint-1"). Sets up the mesh's
    /// global config ([`setup_config`]); iceoryx2's own signal handling is off —
    /// each process handles SIGINT/SIGTERM itself.
    pub fn join(mesh: &str, node_name: &str) -> Result<Self, MeshError> {
        let cfg = setup_config(mesh)?;
        let name = NodeName::new(node_name).map_err(|e| err("node", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| err("node", e))?;
        Ok(Self { node, name: mesh.to_string() })
    }

    /// The mesh name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// Remove what dead nodes of this mesh left behind (cheap; call now and then).
    pub fn cleanup_dead_nodes(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
    }

    fn name_of(&self, id: ServiceId) -> Result<(String, ServiceName), MeshError> {
        let text = service_name(&self.name, id);
        let name = ServiceName::new(&text).map_err(|e| err(text.clone(), e))?;
        Ok((text, name))
    }

    fn pubsub<T: Debug + ZeroCopySend + 'static>(
        &self,
        id: ServiceId,
        buffer: usize,
        history: usize,
    ) -> Result<PubSub<T>, MeshError> {
        self.pubsub_with_ports(id, buffer, history, MAX_JOINTS + 4, 8)
    }

    /// A joint's own service (state, reference, command): one publisher and
    /// one subscriber, with room for a restarted process's port beside a dead
    /// one's until dead-node cleanup removes it. Few ports matter on the tick
    /// path: every send and receive walks the service's connection slots.
    fn joint_pubsub<T: Debug + ZeroCopySend + 'static>(
        &self,
        id: ServiceId,
        buffer: usize,
        history: usize,
    ) -> Result<PubSub<T>, MeshError> {
        self.pubsub_with_ports(id, buffer, history, JOINT_SERVICE_PORTS, JOINT_SERVICE_PORTS)
    }

    fn pubsub_with_ports<T: Debug + ZeroCopySend + 'static>(
        &self,
        id: ServiceId,
        buffer: usize,
        history: usize,
        publishers: usize,
        subscribers: usize,
    ) -> Result<PubSub<T>, MeshError> {
        let (text, name) = self.name_of(id)?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(publishers)
            .max_subscribers(subscribers)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(buffer)
            .history_size(history)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| err(text, e))
    }

    fn event(&self, id: ServiceId) -> Result<Event, MeshError> {
        let (text, name) = self.name_of(id)?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(MAX_JOINTS + 4)
            .max_listeners(8)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| err(text, e))
    }

    /// `joint/<joint>/state`, a "latest value": a subscriber sees the newest
    /// sample only (a buffer of one), and a (re)started one gets it at once.
    pub fn joint_state(&self, joint: u32) -> Result<PubSub<JointState>, MeshError> {
        self.joint_pubsub(ServiceId::JointState(joint), 1, 1)
    }

    /// `joint/<joint>/reference`: a buffer of [`REFERENCE_BUFFER`] windows, with the
    /// same history so a restarted controller receives the windows ahead at once.
    pub fn joint_reference(&self, joint: u32) -> Result<PubSub<ReferenceWindow>, MeshError> {
        self.joint_pubsub(ServiceId::JointReference(joint), REFERENCE_BUFFER, REFERENCE_BUFFER)
    }

    /// `joint/<joint>/command`: a short buffer, so a late command of tick k-1 does
    /// not hide the command of tick k; no history (nobody joins needing the
    /// last command, and keeping it costs every send).
    pub fn joint_command(&self, joint: u32) -> Result<PubSub<JointCommand>, MeshError> {
        self.joint_pubsub(ServiceId::JointCommand(joint), 4, 0)
    }

    /// `joint/<joint>/wake` event.
    pub fn joint_wake(&self, joint: u32) -> Result<Event, MeshError> {
        self.event(ServiceId::JointWake(joint))
    }

    /// `gateway/wake` event.
    pub fn gateway_wake(&self) -> Result<Event, MeshError> {
        self.event(ServiceId::GatewayWake)
    }

    /// `plant/state`: [`PLANT_STATE_BUFFER`] samples for each observer.
    pub fn plant_state(&self) -> Result<PubSub<PlantState>, MeshError> {
        self.pubsub_with_ports(ServiceId::PlantState, PLANT_STATE_BUFFER, 1, 2, PLANT_STATE_OBSERVERS)
    }

    /// `plant/tick` event: the observers of `plant/state` (the launcher, the
    /// reference generator, the logger) wait on it. The gateway notifies it
    /// every 16 ticks, not every tick (each wake-up competes with the
    /// critical path); a client that has sent the launcher or the generator
    /// a request notifies it too, so they take it at once, not up to 16
    /// ticks later (`ctl`, the launcher forwarding a motion command, a
    /// setpoint stream).
    pub fn plant_tick(&self) -> Result<Event, MeshError> {
        self.event(ServiceId::PlantTick)
    }

    /// `plant/reading` (an outside plant): the gateway's subscriber keeps
    /// the last 16 readings (it takes the newest); history 1, so a gateway
    /// that joins after the plant's first reading still gets it.
    pub fn plant_reading(&self) -> Result<PubSub<crate::PlantReading>, MeshError> {
        self.pubsub_with_ports(ServiceId::PlantReading, 16, 1, 2, 2)
    }

    /// `plant/reading-event` event.
    pub fn plant_reading_event(&self) -> Result<Event, MeshError> {
        self.event(ServiceId::PlantReadingEvent)
    }

    /// `plant/torques` (an outside plant): as `plant/reading`, the other way.
    pub fn plant_torques(&self) -> Result<PubSub<crate::PlantTorques>, MeshError> {
        self.pubsub_with_ports(ServiceId::PlantTorques, 16, 1, 2, 2)
    }

    /// `plant/torques-event` event.
    pub fn plant_torques_event(&self) -> Result<Event, MeshError> {
        self.event(ServiceId::PlantTorquesEvent)
    }

    /// `mesh/ready`: announcements, with history so a late subscriber sees them all.
    pub fn ready(&self) -> Result<PubSub<Ready>, MeshError> {
        self.pubsub(ServiceId::Ready, 4 * MAX_JOINTS, 4 * MAX_JOINTS)
    }

    /// `mesh/ready-event` event.
    pub fn ready_event(&self) -> Result<Event, MeshError> {
        self.event(ServiceId::ReadyEvent)
    }
}

type ControlBuilder = iceoryx2::service::builder::request_response::Builder<CtlRequest, (), CtlResponse, (), Ipc>;

/// An opened request-response service of the mesh.
pub type ReqRes<Q, A> = iceoryx2::service::port_factory::request_response::PortFactory<Ipc, Q, (), A, ()>;

impl Mesh {
    /// `mesh/events`: a buffer of 256 events per observer.
    pub fn events(&self) -> Result<PubSub<MeshEvent>, MeshError> {
        self.pubsub(ServiceId::Events, 256, 0)
    }

    fn control_builder(&self) -> Result<(String, ControlBuilder), MeshError> {
        let (text, name) = self.name_of(ServiceId::Control)?;
        let b = self
            .node
            .service_builder(&name)
            .request_response::<CtlRequest, CtlResponse>()
            .max_clients(8)
            .max_servers(1)
            .max_nodes(MAX_NODES);
        Ok((text, b))
    }

    /// `mesh/control`, created by the launcher (its one server).
    pub fn control_create(&self) -> Result<ReqRes<CtlRequest, CtlResponse>, MeshError> {
        let (text, b) = self.control_builder()?;
        b.open_or_create().map_err(|e| err(text, e))
    }

    /// `mesh/control`, opened by `neuromesh ctl`: fails if no launcher serves this mesh.
    pub fn control_open(&self) -> Result<ReqRes<CtlRequest, CtlResponse>, MeshError> {
        let (text, b) = self.control_builder()?;
        b.open().map_err(|e| err(text, e))
    }

    /// `reference/motion`: the launcher's client and the reference
    /// generator's server (a restarted generator opens it again).
    pub fn motion(&self) -> Result<ReqRes<MotionRequest, MotionReply>, MeshError> {
        self.launcher_to_one(ServiceId::Motion, 1)
    }

    /// `reference/setpoints`: streaming clients publish, the reference
    /// generator (and a restarted one) subscribes; a buffer of
    /// [`SETPOINT_BUFFER`] (the generator takes the newest each wake-up),
    /// no history (a restarted generator replays motion.json, not old setpoints).
    pub fn setpoints(&self) -> Result<PubSub<Setpoint>, MeshError> {
        self.pubsub_with_ports(ServiceId::Setpoints, SETPOINT_BUFFER, 0, SETPOINT_CLIENTS, 2)
    }

    /// `reference/applied`: the generator (and a restarted one) publishes
    /// each setpoint it applies; the launcher and [`APPLIED_OBSERVERS`] - 1
    /// more subscribe, each with a buffer of [`APPLIED_BUFFER`].
    pub fn applied(&self) -> Result<PubSub<SetpointApplied>, MeshError> {
        self.pubsub_with_ports(ServiceId::Applied, APPLIED_BUFFER, 0, 2, APPLIED_OBSERVERS)
    }

    /// `joint/<joint>/tune`: the launcher's client and controller `joint`'s
    /// server, which takes at most one request per tick, before the tick's
    /// step. Two servers: a restarted controller's may come up before the
    /// dead one's port is cleaned.
    pub fn joint_tune(&self, joint: u32) -> Result<ReqRes<TuneRequest, TuneReply>, MeshError> {
        self.launcher_to_one(ServiceId::JointTune(joint), 2)
    }

    /// A request-response service from the launcher (and at most one other
    /// client) to one process, `servers` ports of it at a time.
    fn launcher_to_one<Q, A>(&self, id: ServiceId, servers: usize) -> Result<ReqRes<Q, A>, MeshError>
    where
        Q: Debug + ZeroCopySend + 'static,
        A: Debug + ZeroCopySend + 'static,
    {
        let (text, name) = self.name_of(id)?;
        self.node
            .service_builder(&name)
            .request_response::<Q, A>()
            .max_clients(2)
            .max_servers(servers)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| err(text, e))
    }
}

/// Remove every file the mesh left under /dev/shm and /tmp/iceoryx2, and its
/// config file. For the launcher at the end of a run (and tests), after all the
/// mesh's processes have exited. Returns how many entries were removed.
pub fn remove_mesh_files(mesh: &str) -> usize {
    let prefix = iceoryx2_prefix(mesh);
    let mut removed = 0;
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        removed += remove_prefixed(std::path::Path::new(dir), &prefix);
    }
    if std::fs::remove_file(config_path(mesh)).is_ok() {
        removed += 1;
    }
    removed
}

/// Count the files of `mesh` still present under /dev/shm and /tmp/iceoryx2.
pub fn count_mesh_files(mesh: &str) -> usize {
    let prefix = iceoryx2_prefix(mesh);
    ["/dev/shm", "/tmp/iceoryx2"].iter().map(|d| walk(std::path::Path::new(d), &prefix, &mut |_| {})).sum()
}

/// The bytes of `mesh`'s files under /dev/shm now: (their sizes, the memory
/// they hold). A segment's pages are taken when first written, so the first
/// can exceed the second; /dev/shm must have room for the first.
pub fn mesh_shm_bytes(mesh: &str) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let (mut size, mut held) = (0, 0);
    walk(std::path::Path::new("/dev/shm"), &iceoryx2_prefix(mesh), &mut |p| {
        if let Ok(m) = std::fs::metadata(p) {
            size += m.len();
            held += m.blocks() * 512;
        }
    });
    (size, held)
}

fn remove_prefixed(dir: &std::path::Path, prefix: &str) -> usize {
    walk(dir, prefix, &mut |p| {
        let _ = if p.is_dir() { std::fs::remove_dir_all(p) } else { std::fs::remove_file(p) };
    })
}

/// Visit (recursively) every entry below `dir` whose file name starts with `prefix`.
fn walk(dir: &std::path::Path, prefix: &str, f: &mut dyn FnMut(&std::path::Path)) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut n = 0;
    for entry in entries.flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().starts_with(prefix) {
            f(&path);
            n += 1;
        } else if path.is_dir() {
            n += walk(&path, prefix, f);
        }
    }
    n
}

/// The descriptor `listener` sleeps on, borrowed from it, so a process can
/// wait on it with a finer timeout than iceoryx2's own (the gateway's `ppoll`
/// with a nanosecond deadline, `nm_runtime::wait_readable_until`). Poll it
/// only: never read it or close it, the listener owns it.
///
/// The crate's one `unsafe` (it denies the rest): iceoryx2 hands out the
/// descriptor only through an `unsafe` accessor, and this crate is the only one
/// that names iceoryx2's types for the others (`nm-runtime`, the OS layer,
/// stays free of iceoryx2).
#[allow(unsafe_code)]
pub fn listener_fd(listener: &iceoryx2::port::listener::Listener<Ipc>) -> std::os::fd::BorrowedFd<'_> {
    use iceoryx2::prelude::FileDescriptorBased;
    // SAFETY: `native_handle` is unsafe because a copied descriptor may outlive
    // its owner; here it is borrowed for the listener's lifetime, over which
    // iceoryx2 keeps the descriptor open and unchanged (its `Listener` says so),
    // and a `FileDescriptor` is never -1 (iceoryx2 refuses negative values).
    unsafe { std::os::fd::BorrowedFd::borrow_raw(listener.file_descriptor().native_handle()) }
}

/// A process's announcement on `mesh/ready`; keep it for the life of the process
/// (the announcement stays in the service's history while the publisher lives,
/// so a subscriber that comes later still sees it).
pub struct Announcement {
    _publisher: iceoryx2::port::publisher::Publisher<Ipc, Ready, ()>,
}

impl Mesh {
    /// Announce this process (`kind` from [`process_kind`], `joint` 1-based or 0).
    pub fn announce(&self, kind: u32, joint: u32) -> Result<Announcement, MeshError> {
        let what = service_name(&self.name, ServiceId::Ready);
        let publisher = self.ready()?.publisher_builder().create().map_err(|e| err(what.clone(), e))?;
        let ready = Ready { kind, joint, pid: std::process::id(), _reserved: 0 };
        publisher.send_copy(ready).map_err(|e| err(what.clone(), e))?;
        let notifier = self.ready_event()?.notifier_builder().create().map_err(|e| err(what.clone(), e))?;
        notifier.notify().map_err(|e| err(what, e))?;
        Ok(Announcement { _publisher: publisher })
    }
}

/// Connect tick-path ports to their peers now (iceoryx2
/// `update_connections`), not at their first send or receive: the first
/// send and receive set up iceoryx2's connections and map the data
/// segments. With the page faults of first use (`nm_runtime::prefault`),
/// that made tick 0 take 0.6–1.4 ms, a miss in a third of realtime runs.
/// A port that cannot connect now is connected on the tick path as before,
/// so `who` only reports it.
pub fn connect_now<'a>(who: &str, ports: impl IntoIterator<Item = (String, &'a dyn UpdateConnections)>) {
    let failed: Vec<String> = ports
        .into_iter()
        .filter_map(|(name, port)| port.update_connections().err().map(|e| format!("{name}: {e:?}")))
        .collect();
    if !failed.is_empty() {
        eprintln!("{who}: not connected before the first tick (retried on the tick path): {}", failed.join("; "));
    }
}

#[cfg(test)]
mod config_tests {
    /// Threads of one process joining one mesh at once (the bridge's two
    /// sides do) each write the config file through a name of their own.
    #[test]
    fn threads_joining_one_mesh_at_once_all_get_its_config() {
        let mesh = format!("t-cfg-race-{}", std::process::id());
        let threads: Vec<_> = (0..8)
            .map(|_| {
                let mesh = mesh.clone();
                std::thread::spawn(move || (0..50).filter(|_| super::setup_config(&mesh).is_err()).count())
            })
            .collect();
        let failed: usize = threads.into_iter().map(|t| t.join().unwrap()).sum();
        let _ = std::fs::remove_file(super::config_path(&mesh));
        assert_eq!(failed, 0, "{failed} of 400 set-ups failed");
    }
}
