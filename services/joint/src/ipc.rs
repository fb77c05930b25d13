//! The controller's iceoryx2 ports: its own joint's services only.

use anyhow::Context;
use ipc_types::iceoryx2::port::update_connections::UpdateConnections;
use ipc_types::iceoryx2::port::{
    listener::Listener, notifier::Notifier, publisher::Publisher, server::Server, subscriber::Subscriber,
};
use ipc_types::mesh::Ipc;
use ipc_types::{JointCommand, JointState, Mesh, MeshEvent, ReferenceWindow, TuneReply, TuneRequest};

use crate::step::ReferenceRing;

pub struct Ports {
    joint: u32,
    state: Subscriber<Ipc, JointState, ()>,
    reference: Subscriber<Ipc, ReferenceWindow, ()>,
    command: Publisher<Ipc, JointCommand, ()>,
    wake: Listener<Ipc>,
    gateway: Notifier<Ipc>,
    events: Publisher<Ipc, MeshEvent, ()>,
    /// `joint/<i>/tune`: gain changes from the launcher (`ctl set`).
    tune: Server<Ipc, TuneRequest, (), TuneReply, ()>,
    /// `run.wakeup = "futex"`: the mesh's per-tick wake-up and its joint count
    /// (the state and command events are then not used on the tick path).
    signal: Option<(nm_runtime::TickSignal, u32)>,
    /// Test hook ([`DieAfterPublish`]): crash between a command's publish and its count.
    die_after_publish: Option<DieAfterPublish>,
}

/// Test hook (docs/supervision.md, "Testing hooks"):
/// `NEUROMESH_FAULT_JOINT_DIE_AFTER_PUBLISH=J@K@MARKER` makes joint J's
/// controller abort right after publishing its command for tick K, before
/// counting it into the tick's answers — the one moment the futex wake-up
/// cannot see a death. It fires once: it makes the file MARKER first (a
/// restarted controller, which answers tick K again, finds it and goes on).
struct DieAfterPublish {
    tick: u64,
    marker: std::path::PathBuf,
}

impl DieAfterPublish {
    fn from_env(joint: u32) -> Option<Self> {
        let spec = std::env::var("NEUROMESH_FAULT_JOINT_DIE_AFTER_PUBLISH").ok()?;
        let mut parts = spec.splitn(3, '@');
        let (j, tick, marker) = (parts.next()?.parse::<u32>().ok()?, parts.next()?.parse().ok()?, parts.next()?);
        (j == joint).then(|| Self { tick, marker: marker.into() })
    }

    /// Abort now if this command is the one, and the hook has not fired yet.
    fn maybe_die(&self, tick: u64) {
        if tick == self.tick && std::fs::OpenOptions::new().write(true).create_new(true).open(&self.marker).is_ok() {
            std::process::abort();
        }
    }
}

impl Ports {
    pub fn open(mesh: &Mesh, joint: u32, signal: Option<(nm_runtime::TickSignal, u32)>) -> anyhow::Result<Self> {
        let ctx = || format!("joint {joint}: services");
        Ok(Self {
            joint,
            state: mesh.joint_state(joint)?.subscriber_builder().create().with_context(ctx)?,
            reference: mesh.joint_reference(joint)?.subscriber_builder().create().with_context(ctx)?,
            command: mesh.joint_command(joint)?.publisher_builder().create().with_context(ctx)?,
            wake: mesh.joint_wake(joint)?.listener_builder().create().with_context(ctx)?,
            gateway: mesh.gateway_wake()?.notifier_builder().create().with_context(ctx)?,
            events: mesh.events()?.publisher_builder().create().with_context(ctx)?,
            tune: mesh.joint_tune(joint)?.server_builder().create().with_context(ctx)?,
            signal,
            die_after_publish: DieAfterPublish::from_env(joint),
        })
    }

    /// Connect the tick path's ports (the state subscriber, the command
    /// publisher) to the gateway's now, not in the first tick
    /// ([`ipc_types::mesh::connect_now`]).
    pub fn connect(&self) {
        let who = format!("joint {}", self.joint);
        ipc_types::mesh::connect_now(
            &who,
            [
                ("state".to_string(), &self.state as &dyn UpdateConnections),
                ("command".to_string(), &self.command as &dyn UpdateConnections),
            ],
        );
    }

    /// The joint these ports are of, 1-based.
    pub fn joint(&self) -> u32 {
        self.joint
    }

    /// Publish an event about this joint on mesh/events.
    pub fn event(&self, kind: u32, value: f64) {
        self.event_detail(kind, value, 0);
    }

    /// [`Ports::event`] with a kind-specific code.
    pub fn event_detail(&self, kind: u32, value: f64, detail: u32) {
        let _ = self.events.send_copy(MeshEvent { detail, ..MeshEvent::new(0, kind, self.joint, value) });
    }

    /// Take at most one gain change the launcher sent, answer it with
    /// `apply`'s reply. Called once per tick before the step: one receive
    /// (a lock and a look at the client list) when nothing was sent.
    pub fn take_tune(&self, apply: impl FnOnce(&TuneRequest) -> TuneReply) -> anyhow::Result<()> {
        let Some(request) = self.tune.receive().with_context(|| format!("joint {}: tune", self.joint))? else {
            return Ok(());
        };
        let reply = apply(request.payload());
        // The launcher gave up waiting (or died): nothing to tell.
        let _ = request.send_copy(reply);
        Ok(())
    }

    /// Sleep until woken (state or reference published) or `timeout`.
    pub fn wait(&self, timeout: std::time::Duration) {
        let _ = self.wake.timed_wait(|_| {}, timeout);
    }

    /// The tick sequence of the futex wake-up (0 with the event): read it
    /// before looking for a new state, and sleep on it with [`Ports::wait_tick`].
    pub fn tick_sequence(&self) -> u32 {
        self.signal.as_ref().map_or(0, |(s, _)| s.sequence())
    }

    /// Sleep until the next tick's state may be in: with the futex wake-up
    /// while the tick sequence is still `seen` (no lost wake-up: the gateway
    /// bumps it after the states are out), with the event until notified; at
    /// most `timeout`.
    pub fn wait_tick(&self, seen: u32, timeout: std::time::Duration) {
        match &self.signal {
            Some((s, _)) => s.wait_tick(seen, timeout),
            None => self.wait(timeout),
        }
    }

    /// Take up to `max` queued reference windows into `ring`, oldest first.
    pub fn drain_references(&self, ring: &mut ReferenceRing, max: usize) -> anyhow::Result<()> {
        for _ in 0..max {
            let Some(w) = self.reference.receive().with_context(|| format!("joint {}: reference", self.joint))? else {
                break;
            };
            ring.insert(*w);
        }
        Ok(())
    }

    /// The newest state sample: the service keeps only the latest (a buffer
    /// of one, overflowing), so one receive is enough — a state that lands
    /// after it is taken on the next pass of the loop.
    pub fn latest_state(&self) -> anyhow::Result<Option<JointState>> {
        Ok(self.state.receive().with_context(|| format!("joint {}: state", self.joint))?.map(|s| *s))
    }

    pub fn send_command(&self, c: JointCommand) -> anyhow::Result<()> {
        self.command.send_copy(c).with_context(|| format!("joint {}: send command", self.joint))?;
        if let Some(d) = &self.die_after_publish {
            d.maybe_die(c.tick);
        }
        match &self.signal {
            Some((s, joints)) => s.answered(*joints),
            None => self.gateway.notify().map(|_| ()).with_context(|| format!("joint {}: wake gateway", self.joint))?,
        }
        Ok(())
    }
}
