//! The gateway's iceoryx2 ports.

use anyhow::Context;
use ipc_types::iceoryx2::port::update_connections::UpdateConnections;
use ipc_types::iceoryx2::port::{listener::Listener, notifier::Notifier, publisher::Publisher, subscriber::Subscriber};
use ipc_types::mesh::Ipc;
use ipc_types::{event_kind, process_kind, JointCommand, JointState, Mesh, MeshEvent, PlantState, Ready};

/// Ticks between wake-ups of the plant/state observers (well inside both the
/// launcher's 4096-sample buffer and the reference generator's 128-tick margin).
pub const PLANT_TICK_EVERY: u64 = 16;

/// What the wake-up looked like before the gateway looked for commands
/// ([`Ports::wakeup_seen`]).
#[derive(Debug, Clone, Copy)]
pub enum Seen {
    /// iceoryx2 event: notifications drained.
    Notifications(u64),
    /// Futex: the answer count.
    Answers(u32),
}

pub struct JointPorts {
    pub state: Publisher<Ipc, JointState, ()>,
    pub wake: Notifier<Ipc>,
    pub command: Subscriber<Ipc, JointCommand, ()>,
}

pub struct Ports {
    pub joints: Vec<JointPorts>,
    pub commands_in: Listener<Ipc>,
    /// `commands_in`'s descriptor, for precise waits: open as long as
    /// `commands_in`, which lives as long as `Ports`.
    commands_fd: std::os::fd::RawFd,
    pub plant: Publisher<Ipc, PlantState, ()>,
    pub plant_tick: Notifier<Ipc>,
    pub ready: Subscriber<Ipc, Ready, ()>,
    pub ready_in: Listener<Ipc>,
    pub events: Publisher<Ipc, MeshEvent, ()>,
    /// `run.wakeup = "futex"`: the per-tick wake-up in shared memory (the
    /// states' and commands' events are then not used).
    pub signal: Option<nm_runtime::TickSignal>,
}

fn joint_ports(mesh: &Mesh, joint: u32) -> anyhow::Result<JointPorts> {
    let ctx = || format!("gateway: joint {joint} services");
    Ok(JointPorts {
        state: mesh.joint_state(joint)?.publisher_builder().create().with_context(ctx)?,
        wake: mesh.joint_wake(joint)?.notifier_builder().create().with_context(ctx)?,
        command: mesh.joint_command(joint)?.subscriber_builder().create().with_context(ctx)?,
    })
}

impl Ports {
    pub fn open(mesh: &Mesh, joints: usize, signal: Option<nm_runtime::TickSignal>) -> anyhow::Result<Self> {
        let joints = (1..=joints as u32).map(|j| joint_ports(mesh, j)).collect::<anyhow::Result<_>>()?;
        let ctx = "gateway: mesh services";
        let commands_in: Listener<Ipc> = mesh.gateway_wake()?.listener_builder().create().context(ctx)?;
        let commands_fd = std::os::fd::AsRawFd::as_raw_fd(&ipc_types::mesh::listener_fd(&commands_in));
        Ok(Self {
            joints,
            commands_in,
            commands_fd,
            plant: mesh.plant_state()?.publisher_builder().create().context(ctx)?,
            plant_tick: mesh.plant_tick()?.notifier_builder().create().context(ctx)?,
            ready: mesh.ready()?.subscriber_builder().create().context(ctx)?,
            ready_in: mesh.ready_event()?.listener_builder().create().context(ctx)?,
            events: mesh.events()?.publisher_builder().create().context(ctx)?,
            signal,
        })
    }

    /// Connect every tick-path port to the controllers' and observers' now,
    /// before tick 0 ([`ipc_types::mesh::connect_now`]).
    pub fn connect(&self) {
        let joints = self.joints.iter().enumerate().flat_map(|(j, p)| {
            [
                (format!("joint {} state", j + 1), &p.state as &dyn UpdateConnections),
                (format!("joint {} command", j + 1), &p.command as &dyn UpdateConnections),
            ]
        });
        let plant = ("plant state".to_string(), &self.plant as &dyn UpdateConnections);
        ipc_types::mesh::connect_now("gateway", joints.chain([plant]));
    }

    /// Publish tick k's state to joint j (0-based) and wake its controller
    /// (with the futex wake-up: [`Ports::send_states`] wakes them all at once).
    fn send_state(&self, j: usize, state: JointState) -> anyhow::Result<()> {
        let p = &self.joints[j];
        p.state.send_copy(state).with_context(|| format!("gateway: send joint {} state", j + 1))?;
        if self.signal.is_none() {
            p.wake.notify().with_context(|| format!("gateway: wake joint {}", j + 1))?;
        }
        Ok(())
    }

    /// Publish every joint's state of a tick and wake the controllers. With
    /// the futex wake-up the answer count is reset before the first state
    /// goes out (a controller awake already answers into this tick's count)
    /// and one broadcast wakes all after the last.
    pub fn send_states(&self, states: &[JointState]) -> anyhow::Result<()> {
        if let Some(s) = &self.signal {
            s.reset_answers();
        }
        for (j, st) in states.iter().enumerate() {
            self.send_state(j, *st)?;
        }
        if let Some(s) = &self.signal {
            s.broadcast();
        }
        Ok(())
    }

    /// Connect joint j's state publisher to a subscriber that came since the
    /// last send (a restarted controller), which then receives the state
    /// last sent, from the history.
    pub fn offer_state(&self, j: usize) {
        let _ = self.joints[j].state.update_connections();
    }

    /// Take joint j's command for `tick` if it has arrived (older ones are
    /// discarded). None newer can be queued (tick + 1's state is not out), so
    /// the look stops at the match: one receive per joint and tick.
    pub fn take_command(&self, j: usize, tick: u64) -> anyhow::Result<Option<JointCommand>> {
        while let Some(s) =
            self.joints[j].command.receive().with_context(|| format!("gateway: joint {} command", j + 1))?
        {
            if s.tick == tick {
                return Ok(Some(*s));
            }
        }
        Ok(None)
    }

    /// Publish a joint's fallback transition, if any, on mesh/events (rare: not every tick).
    pub fn report(&self, tick: u64, j: usize, t: crate::Transition, fallback_ticks: u64) {
        let kind = match t {
            crate::Transition::None => return,
            crate::Transition::FallbackEngaged => event_kind::FALLBACK_ENGAGED,
            crate::Transition::ControlRestored => event_kind::CONTROL_RESTORED,
        };
        let e = MeshEvent::new(tick, kind, j as u32 + 1, fallback_ticks as f64);
        let _ = self.events.send_copy(e);
    }

    /// A joint crossed a limit: on mesh/events (value: by how much; detail: which).
    pub fn limit(&self, tick: u64, j: usize, which: u32, excess: f64) {
        let e = MeshEvent { detail: which, ..MeshEvent::new(tick, event_kind::LIMIT_CROSSED, j as u32 + 1, excess) };
        let _ = self.events.send_copy(e);
    }

    /// Tell the mesh the plant stopped (the launcher names it when the gateway exits).
    pub fn plant_fault(&self, tick: u64, f: &nm_plant::PlantFault) {
        let e = MeshEvent::new(tick, event_kind::PLANT_FAULT, f.joint, f.kind.code() as f64);
        let _ = self.events.send_copy(e);
    }

    /// The wake-up's state, read before the commands are looked at: the
    /// event's notifications drained (iceoryx2), or the answer count (futex).
    pub fn wakeup_seen(&self) -> Seen {
        match &self.signal {
            Some(s) => Seen::Answers(s.answers()),
            None => Seen::Notifications(self.commands_in.try_wait(|_| {}).unwrap_or(0)),
        }
    }

    /// Whether the commands are worth a look, given the wake-up's state: with
    /// the futex once the count has reached the joints (a late answer to the
    /// tick before may count too: then a look finds one missing and the
    /// gateway sleeps on for the next answer); with the event always.
    pub fn worth_looking(&self, seen: Seen, joints: usize) -> bool {
        match seen {
            Seen::Answers(n) => n as usize >= joints,
            Seen::Notifications(_) => true,
        }
    }

    /// Sleep until a command is signalled or `deadline_ns`, given what the
    /// wake-up looked like before the commands were checked.
    ///
    /// Futex: sleep while the answer count is still what it was (a command
    /// published after the look has already changed it: no lost wake-up).
    ///
    /// Event: sleep only after a drain that found no notification (precise:
    /// see [`nm_runtime::wait_readable_until`]). iceoryx2 sends a notifier's
    /// wake-up datagram only when the listener's state was idle, and a drain
    /// can leave the state "notified" with the datagram consumed — sleeping
    /// then would lose the next notification (seen: a 2 s lockstep stall, the
    /// watchdog).
    pub fn wait_for_commands(&self, seen: Seen, deadline_ns: u64) {
        match (seen, &self.signal) {
            (Seen::Answers(n), Some(s)) => s.wait_answers(n, deadline_ns),
            (Seen::Notifications(0), _) => {
                nm_runtime::wait_readable_until(self.commands_fd, deadline_ns);
            }
            _ => {} // a drain found a notification: look again before sleeping
        }
    }

    /// Publish the plant state and wake observers.
    /// Observers (launcher, reference generator) are woken every
    /// [`PLANT_TICK_EVERY`] ticks and on the last, not every tick: each wake-up
    /// is a process competing with the critical path for the cores, and both
    /// read everything buffered when they wake.
    pub fn publish_plant(&self, state: PlantState) -> anyhow::Result<()> {
        self.plant.send_copy(state).context("gateway: send plant state")?;
        if state.tick.is_multiple_of(PLANT_TICK_EVERY) || state.flags & ipc_types::state_flags::LAST_TICK != 0 {
            self.plant_tick.notify().context("gateway: notify plant tick")?;
        }
        Ok(())
    }

    /// Which joints (1-based) and whether the reference generator have announced themselves.
    pub fn collect_ready(&self, joints: &mut [bool], reference: &mut bool) -> anyhow::Result<()> {
        let _ = self.ready_in.try_wait(|_| {});
        while let Some(r) = self.ready.receive().context("gateway: mesh/ready")? {
            match r.kind {
                process_kind::JOINT if (1..=joints.len() as u32).contains(&r.joint) => {
                    joints[r.joint as usize - 1] = true
                }
                process_kind::REFERENCE => *reference = true,
                _ => {}
            }
        }
        Ok(())
    }
}
