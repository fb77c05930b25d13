//! The controller's iceoryx2 ports: its own joint's services only.

use anyhow::Context;
use ipc_types::iceoryx2::port::{listener::Listener, notifier::Notifier, publisher::Publisher, subscriber::Subscriber};
use ipc_types::mesh::Ipc;
use ipc_types::{JointCommand, JointState, Mesh, MeshEvent, ReferenceWindow};

use crate::step::ReferenceRing;

pub struct Ports {
    joint: u32,
    state: Subscriber<Ipc, JointState, ()>,
    reference: Subscriber<Ipc, ReferenceWindow, ()>,
    command: Publisher<Ipc, JointCommand, ()>,
    wake: Listener<Ipc>,
    gateway: Notifier<Ipc>,
    events: Publisher<Ipc, MeshEvent, ()>,
}

impl Ports {
    pub fn open(mesh: &Mesh, joint: u32) -> anyhow::Result<Self> {
        let ctx = || format!("joint {joint}: services");
        Ok(Self {
            joint,
            state: mesh.joint_state(joint)?.subscriber_builder().create().with_context(ctx)?,
            reference: mesh.joint_reference(joint)?.subscriber_builder().create().with_context(ctx)?,
            command: mesh.joint_command(joint)?.publisher_builder().create().with_context(ctx)?,
            wake: mesh.joint_wake(joint)?.listener_builder().create().with_context(ctx)?,
            gateway: mesh.gateway_wake()?.notifier_builder().create().with_context(ctx)?,
            events: mesh.events()?.publisher_builder().create().with_context(ctx)?,
        })
    }

    /// Publish an event about this joint on mesh/events.
    pub fn event(&self, kind: u32, value: f64) {
        let _ = self.events.send_copy(MeshEvent { tick: 0, kind, joint: self.joint, value });
    }

    /// Sleep until woken (state or reference published) or `timeout`.
    pub fn wait(&self, timeout: std::time::Duration) {
        let _ = self.wake.timed_wait(|_| {}, timeout);
    }

    pub fn drain_references(&self, ring: &mut ReferenceRing) -> anyhow::Result<()> {
        while let Some(w) = self.reference.receive().with_context(|| format!("joint {}: reference", self.joint))? {
            ring.insert(*w);
        }
        Ok(())
    }

    /// The newest state sample (the service keeps only the latest).
    pub fn latest_state(&self) -> anyhow::Result<Option<JointState>> {
        let mut latest = None;
        while let Some(s) = self.state.receive().with_context(|| format!("joint {}: state", self.joint))? {
            latest = Some(*s);
        }
        Ok(latest)
    }

    pub fn send_command(&self, c: JointCommand) -> anyhow::Result<()> {
        self.command.send_copy(c).with_context(|| format!("joint {}: send command", self.joint))?;
        self.gateway.notify().with_context(|| format!("joint {}: wake gateway", self.joint))?;
        Ok(())
    }
}
