//! The outside plant (`[plant] backend = "external"`, docs/external-plant.md):
//! the arm, or its simulator, is another process, in any language, on the
//! mesh's standard iceoryx2 services. It publishes its joint readings on
//! `plant/reading` ([`ipc_types::PlantReading`]) and takes the torques the
//! gateway sends on `plant/torques` ([`ipc_types::PlantTorques`]); each side
//! wakes the other with an event.
//!
//! * Lockstep: the plant steps when the torques arrive; reading k + 1
//!   answers the torques of reading k, so the mesh is bit-reproducible if
//!   the plant is. A plant silent past the run's watchdog is a fault.
//! * Realtime: the plant's own clock paces the mesh ([`Pacing::Plant`]): the
//!   gateway's tick starts when a reading arrives. A plant silent past
//!   `[plant.external] timeout` is a fault: the joints' fallbacks cannot act
//!   without a plant, so the run stops, with a message naming the plant —
//!   never a hang.

#![forbid(unsafe_code)]

use anyhow::Context;
use ipc_types::iceoryx2::port::{listener::Listener, notifier::Notifier, publisher::Publisher, subscriber::Subscriber};
use ipc_types::mesh::Ipc;
use ipc_types::plant::{reading_flags, torque_flags};
use ipc_types::{Mesh, PlantReading, PlantTorques, MAX_JOINTS};
use nm_config::{ClockMode, Launch};
use nm_plant::{FaultKind, Guard, Pacing, Plant, PlantFault, Readings};
use nm_runtime::monotonic_ns;

/// The silence after which a realtime outside plant is a fault, when the
/// launch file gives none: 20 periods, at least 10 ms.
pub fn default_timeout(period: f64) -> f64 {
    (20.0 * period).max(0.01)
}

/// The gateway's side of an outside plant.
pub struct ExternalPlant {
    readings: Subscriber<Ipc, PlantReading, ()>,
    reading_in: Listener<Ipc>,
    reading_fd: std::os::fd::RawFd,
    torques: Publisher<Ipc, PlantTorques, ()>,
    torques_wake: Notifier<Ipc>,
    guard: Guard,
    n: usize,
    period: f64,
    clock: ClockMode,
    /// Silence after which the plant is a fault, ns: the first reading, the
    /// rest (lockstep: the run's watchdog; realtime: `[plant.external] timeout`).
    first_timeout_ns: u64,
    timeout_ns: u64,
    /// The reading being answered (None before the first).
    current: Option<PlantReading>,
    /// Realtime: readings that came more than one period after the one before.
    skipped: u64,
}

impl ExternalPlant {
    /// The outside plant of `launch` on `mesh`: its services opened (or
    /// made, for a plant that joins later); nothing waited for yet (the
    /// first [`Plant::read`] waits for the plant's first reading).
    pub fn open(launch: &Launch, mesh: &Mesh) -> anyhow::Result<Self> {
        let n = launch.joint.len();
        let ctx = "gateway: the outside plant's services";
        let reading_in: Listener<Ipc> = mesh.plant_reading_event()?.listener_builder().create().context(ctx)?;
        let reading_fd = std::os::fd::AsRawFd::as_raw_fd(&ipc_types::mesh::listener_fd(&reading_in));
        let period = launch.run.period;
        let section = launch.plant.external.clone().unwrap_or_default();
        let timeout = match launch.run.clock {
            ClockMode::Lockstep => launch.run.watchdog,
            ClockMode::Realtime => section.timeout.unwrap_or_else(|| default_timeout(period)),
        };
        Ok(Self {
            readings: mesh.plant_reading()?.subscriber_builder().create().context(ctx)?,
            reading_in,
            reading_fd,
            torques: mesh.plant_torques()?.publisher_builder().create().context(ctx)?,
            torques_wake: mesh.plant_torques_event()?.notifier_builder().create().context(ctx)?,
            guard: Guard::new(format!("the outside plant (mesh {}, service plant/reading)", mesh.name()), n),
            n,
            period,
            clock: launch.run.clock,
            first_timeout_ns: (section.startup_timeout * 1e9) as u64,
            timeout_ns: (timeout * 1e9) as u64,
            current: None,
            skipped: 0,
        })
    }

    /// Realtime: readings that came more than one period after the one
    /// before (periods the plant ran on held torques).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    fn fault(&mut self, joint: u32, kind: FaultKind, what: String) -> PlantFault {
        let f = PlantFault::new(joint, kind, format!("{}: {what}", self.guard.name()));
        self.send_stop();
        self.guard.fail(f)
    }

    fn send_stop(&self) {
        let t = PlantTorques {
            seq: self.current.map_or(0, |r| r.seq),
            u: [0.0; MAX_JOINTS],
            joints: self.n as u32,
            flags: torque_flags::STOP,
        };
        let _ = self.torques.send_copy(t);
        let _ = self.torques_wake.notify();
    }

    /// The next reading to answer: lockstep, the one with `want`'s seq;
    /// realtime, the newest one newer than the last. None at the deadline.
    fn next_reading(&mut self, want: Option<u64>, deadline_ns: u64) -> Result<Option<PlantReading>, PlantFault> {
        let last = self.current.map(|r| r.seq);
        loop {
            // Drain the wake-ups before looking, so a reading published
            // after the look still wakes the sleep below (no lost wake-up).
            let woken = self.reading_in.try_wait(|_| {}).unwrap_or(0);
            let mut found = None;
            loop {
                match self.readings.receive() {
                    Ok(Some(s)) => {
                        let r = *s;
                        let take = match (want, last) {
                            (Some(w), _) => r.seq == w,
                            (None, Some(l)) => r.seq > l,
                            (None, None) => true,
                        };
                        // A fault or a stop of the plant's own counts whatever its seq.
                        if take || r.flags & (reading_flags::FAULT | reading_flags::STOPPED) != 0 {
                            found = Some(r);
                            if want.is_some() {
                                break;
                            }
                        }
                    }
                    Ok(None) => break,
                    Err(e) => return Err(self.fault(0, FaultKind::LinkLost, format!("cannot receive: {e:?}"))),
                }
            }
            if found.is_some() {
                return Ok(found);
            }
            let now = monotonic_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            if woken == 0 {
                // Wake at least every quarter period: a lost wake-up costs
                // that, not the deadline.
                let slice = ((self.period * 0.25 * 1e9) as u64).max(100_000);
                nm_runtime::wait_readable_until(self.reading_fd, deadline_ns.min(now + slice));
            }
        }
    }

    /// Check a reading and copy it out.
    fn take(&mut self, reading: PlantReading, r: &mut Readings) -> Result<(), PlantFault> {
        if reading.flags & reading_flags::FAULT != 0 {
            let kind = FaultKind::from_code(reading.fault_code);
            let what = format!("stopped on a fault of its own at t = {:.4} s: {}", reading.time, reading.message());
            return Err(self.fault(reading.fault_joint, kind, what));
        }
        if reading.flags & reading_flags::STOPPED != 0 {
            return Err(self.fault(0, FaultKind::Other, format!("stopped by itself at t = {:.4} s", reading.time)));
        }
        if reading.joints as usize != self.n {
            let what = format!("its readings have {} joints, the launch file {}", reading.joints, self.n);
            return Err(self.fault(0, FaultKind::Protocol, what));
        }
        r.skipped = self.current.map_or(0, |prev| {
            let between = reading.seq.saturating_sub(prev.seq + 1);
            // The torques answering the last reading came too late for its
            // period: the plant held the ones before.
            let held = u64::from(reading.applied != prev.seq);
            (between + held).min(u32::MAX as u64) as u32
        });
        self.skipped += u64::from(r.skipped > 0);
        let n = self.n;
        r.time = reading.time;
        r.q.copy_from_slice(&reading.q[..n]);
        r.dq.copy_from_slice(&reading.dq[..n]);
        r.current.copy_from_slice(&reading.current[..n]);
        r.fresh.fill(true);
        r.bad.fill(0);
        if let Some(j) = r.q.iter().position(|q| !q.is_finite()) {
            let what = format!("joint {}: position {} (not finite) at t = {:.4} s", j + 1, r.q[j], reading.time);
            return Err(self.fault(j as u32 + 1, FaultKind::Protocol, what));
        }
        self.current = Some(reading);
        Ok(())
    }
}

impl Plant for ExternalPlant {
    fn joints(&self) -> usize {
        self.n
    }
    fn period(&self) -> f64 {
        self.period
    }
    fn pacing(&self) -> Pacing {
        match self.clock {
            ClockMode::Lockstep => Pacing::Caller,
            ClockMode::Realtime => Pacing::Plant,
        }
    }
    fn read(&mut self, r: &mut Readings) -> Result<(), PlantFault> {
        self.guard.read()?;
        let first = self.current.is_none();
        let timeout = if first { self.first_timeout_ns } else { self.timeout_ns };
        let want = match (self.clock, self.current) {
            (ClockMode::Lockstep, None) => Some(0),
            (ClockMode::Lockstep, Some(c)) => Some(c.seq + 1),
            (ClockMode::Realtime, _) => None,
        };
        match self.next_reading(want, monotonic_ns() + timeout) {
            Ok(Some(reading)) => self.take(reading, r),
            Ok(None) => {
                let since = self.current.map_or("no reading yet".to_string(), |c| {
                    format!("the last was seq {} at t = {:.4} s", c.seq, c.time)
                });
                let what = format!(
                    "no reading for {:.3} s ({since}): it died or hung (is it running, on this mesh?); the mesh stops",
                    timeout as f64 / 1e9
                );
                Err(self.fault(0, FaultKind::Silent, what))
            }
            Err(f) => Err(f),
        }
    }
    fn truth(&self, _q: &mut [f64], _dq: &mut [f64]) -> bool {
        false
    }
    fn write(&mut self, u: &[f64]) -> Result<(), PlantFault> {
        if let Err(f) = self.guard.write(u) {
            self.send_stop();
            return Err(f);
        }
        let seq = self.current.map_or(0, |r| r.seq);
        let mut t = PlantTorques { seq, u: [0.0; MAX_JOINTS], joints: self.n as u32, flags: 0 };
        t.u[..self.n].copy_from_slice(u);
        let sent = self.torques.send_copy(t).map(|_| ()).map_err(|e| format!("{e:?}"));
        let woken = sent.and_then(|()| self.torques_wake.notify().map(|_| ()).map_err(|e| format!("{e:?}")));
        woken.map_err(|e| self.fault(0, FaultKind::LinkLost, format!("cannot send the torques: {e}")))
    }
    fn stop(&mut self) -> Result<(), PlantFault> {
        if self.guard.stop() {
            self.send_stop();
        }
        Ok(())
    }
}

impl Drop for ExternalPlant {
    /// Whatever ends the gateway, the outside plant is told to stop.
    fn drop(&mut self) {
        if !self.guard.stopped() {
            self.send_stop();
        }
    }
}
