//! Watching a run: the loop that drains plant/state (the recorder, the
//! controllers' statuses), mesh/ready and mesh/events into events.log and
//! standard output, acts on what the supervisor saw, and answers
//! `neuromesh ctl` on mesh/control (motion and gain changes are sent on:
//! `motion`, `tune`).

use std::time::Duration;

use anyhow::{bail, Context};
use ipc_types::{ctl_command, event_kind, CtlResponse, MeshEvent};
use nm_runtime::{monotonic_ns, stop_requested};

use super::start::take_ready;
use super::{End, Launcher};
use crate::mesh::children::describe;
use crate::mesh::console::Progress;
use crate::mesh::supervise::Happening;

impl Launcher<'_> {
    /// Watch until the gateway finishes or something fails, recording,
    /// supervising and answering `ctl`.
    pub(super) fn watch_run(&mut self) -> anyhow::Result<End> {
        let mut progress = Progress::new(self.launch.ticks(), !self.args.quiet);
        let mut last_cleanup = monotonic_ns();
        let mut logger_reported = false;
        let mut said_running = false;
        loop {
            let _ = self.watch.plant_tick.timed_wait(|_| {}, Duration::from_millis(20));
            // The motion commands and setpoints the generator applied go into
            // the recorded reference before the states are drained: one
            // applied before a state was published starts after it (its
            // start is REVISION_AHEAD ticks past the plant's tick then).
            self.serve_motion()?;
            self.serve_applied()?;
            let before = self.rec.received;
            self.drain()?;
            if before == 0 && self.rec.received > 0 {
                println!("running: every process is up, the plant is ticking");
            }
            progress.show(self.rec.received);
            self.drain_ready()?;
            if !said_running
                && self.share.as_ref().is_some_and(|s| !s.gateway)
                && self.sup.procs.iter().all(|p| p.ready)
            {
                // A controllers' host records no plant: it is running once its processes are up.
                println!("running: the bridge and every controller here are up");
                said_running = true;
            }
            self.drain_events();
            if self.serve_control()? {
                progress.done();
                return Ok(End::StoppedByCtl);
            }
            self.serve_tune()?;
            if stop_requested() {
                progress.done();
                bail!("interrupted: the mesh was stopped at tick {}", self.rec.received);
            }
            let mut exited = false;
            for h in self.sup.poll(self.rec.time()) {
                exited |= matches!(h, Happening::Exited { .. });
                if let Some(end) = self.happened(h)? {
                    progress.done();
                    return Ok(end);
                }
            }
            if let Some(st) = self.logger.as_mut().and_then(|l| l.poll().filter(|_| !logger_reported)) {
                logger_reported = true;
                self.log
                    .line(self.rec.time(), &format!("logger exited ({}); the run goes on without it", describe(st)));
            }
            if exited || monotonic_ns() - last_cleanup > 1_000_000_000 {
                self.mesh.cleanup_dead_nodes();
                last_cleanup = monotonic_ns();
            }
        }
    }

    /// Act on what the supervisor saw; Some when the run is over.
    fn happened(&mut self, h: Happening) -> anyhow::Result<Option<End>> {
        match h {
            Happening::GatewayEnded(Ok(())) => return Ok(Some(End::Completed)),
            Happening::GatewayEnded(Err(e)) => {
                self.drain_events();
                match &self.log.plant_fault {
                    Some(f) => bail!("gateway stopped the motors: {f} (gateway {e})"),
                    None if self.share.as_ref().is_some_and(|s| !s.gateway) => {
                        bail!("the bridge stopped unexpectedly: {e}; this host's controllers are stopped, their joints on their fallbacks on the gateway's host")
                    }
                    None => bail!("gateway stopped unexpectedly: {e}"),
                }
            }
            Happening::Fatal(msg) => bail!("{msg}"),
            Happening::Exited { name, joint, fault, restart_in } => {
                let then = restart_in.map_or(String::new(), |s| format!("; restarting in {s:.2} s"));
                self.log.line(self.rec.time(), &format!("{name} exited: {fault}{then}"));
                self.publish(event_kind::PROCESS_EXITED, joint, 0.0);
            }
            Happening::Restarted { name, joint, pid, restarts } => {
                self.log.line(self.rec.time(), &format!("{name} restarted (pid {pid}, restart {restarts})"));
                self.publish(event_kind::PROCESS_RESTARTED, joint, restarts as f64);
            }
        }
        Ok(None)
    }

    pub(super) fn drain(&mut self) -> anyhow::Result<()> {
        while let Some(s) = self.watch.plant.receive().context("launcher: plant/state")? {
            self.rec.add(&s, monotonic_ns())?;
            self.log_statuses();
        }
        Ok(())
    }

    /// The controllers' status changes (rejected measurements, missing
    /// references) into events.log and onto mesh/events (the viewer).
    pub(super) fn log_statuses(&mut self) {
        let changes: Vec<_> = self.rec.statuses.take_changes().collect();
        for c in changes {
            self.log.line(c.tick() as f64 * self.rec.period(), &c.describe());
            let _ = self.watch.events_out.send_copy(c.event());
        }
    }

    fn drain_ready(&mut self) -> anyhow::Result<()> {
        take_ready(&self.watch, &mut self.sup, None).map(|_| ())
    }

    fn publish(&self, kind: u32, joint: u32, value: f64) {
        self.publish_at(self.rec.received.saturating_sub(1), kind, joint, value);
    }

    pub(super) fn publish_at(&self, tick: u64, kind: u32, joint: u32, value: f64) {
        self.publish_detail(tick, kind, joint, value, 0);
    }

    pub(super) fn publish_detail(&self, tick: u64, kind: u32, joint: u32, value: f64, detail: u32) {
        let _ = self.watch.events_out.send_copy(MeshEvent { detail, ..MeshEvent::new(tick, kind, joint, value) });
    }

    /// Write the mesh's events into events.log and on standard output.
    pub(super) fn drain_events(&mut self) {
        while let Ok(Some(e)) = self.watch.events_in.receive() {
            let what = match e.kind {
                event_kind::FALLBACK_ENGAGED => "fallback engaged (command missed the deadline)".to_string(),
                event_kind::CONTROL_RESTORED => {
                    format!("control handed back to the controller ({} ticks under fallback so far)", e.value)
                }
                event_kind::WARM_START => format!("controller warm-started from its snapshot of tick {}", e.value),
                event_kind::COLD_START if e.value > 0.0 => {
                    "controller started cold (its snapshot was refused)".to_string()
                }
                event_kind::COLD_START => "controller started cold".to_string(),
                event_kind::GAIN_RESTORED => self.gain_restored(&e),
                event_kind::REJOIN => event_kind::rejoin_text(e.value, e.detail),
                event_kind::LIMIT_CROSSED => format!(
                    "{}: the gateway's limit law has it ({})",
                    ipc_types::limit::crossing(e.detail, e.value),
                    match self.launch.supervise.on_limit {
                        nm_config::LimitPolicy::Stop => "the run stops",
                        nm_config::LimitPolicy::Hold => "for the rest of the run",
                    }
                ),
                event_kind::PLANT_FAULT => {
                    let what = ipc_types::plant_fault::describe(e.value as u32);
                    let f = if e.joint > 0 { format!("joint {}: {what}", e.joint) } else { what.to_string() };
                    let t = e.tick as f64 * self.rec.period();
                    self.log.line(t, &format!("plant fault at tick {}: {f}; motors stopped", e.tick));
                    self.log.plant_fault = Some(f);
                    continue;
                }
                event_kind::HOST_LOST | event_kind::HOST_UP => {
                    let host = self.launch.hosts.keys().nth(e.detail as usize).cloned().unwrap_or_default();
                    let on: Vec<String> = (0..self.launch.joint.len())
                        .filter(|&j| self.launch.joint_host(j) == Some(host.as_str()))
                        .map(|j| (j + 1).to_string())
                        .collect();
                    self.sup.remote_link(&host, e.kind == event_kind::HOST_UP);
                    let what = if e.kind == event_kind::HOST_LOST {
                        format!("host {host}: link lost; joints {} on their fallbacks until it returns", on.join(", "))
                    } else {
                        format!("host {host}: link up (joints {})", on.join(", "))
                    };
                    self.log.line(self.rec.time(), &what);
                    continue;
                }
                _ => continue, // the launcher's own events are logged where they happen
            };
            let t = if e.tick > 0 { e.tick as f64 * self.rec.period() } else { self.rec.time() };
            self.log.line(t, &format!("joint {}: {what}", e.joint));
        }
    }

    /// Answer `neuromesh ctl` requests; true if asked to stop the mesh.
    fn serve_control(&mut self) -> anyhow::Result<bool> {
        let mut stop = false;
        while let Some(req) = self.watch.control.receive().context("launcher: mesh/control")? {
            let r = *req.payload();
            if matches!(r.command, ctl_command::MOVE | ctl_command::FOLLOW | ctl_command::HOLD) {
                self.forward_motion(req, &r)?;
                continue;
            }
            if r.command == ctl_command::SET {
                self.forward_tune(req, &r);
                continue;
            }
            let (ok, message) = match r.command {
                ctl_command::STATUS => (true, String::new()),
                ctl_command::KILL => flat(self.sup.kill(r.joint)),
                ctl_command::RESTART => flat(self.sup.restart(r.joint)),
                ctl_command::STOP => {
                    stop = true;
                    (true, "stopping the mesh".to_string())
                }
                other => (false, format!("unknown command {other}")),
            };
            if !message.is_empty() {
                self.log.line(self.rec.time(), &format!("ctl: {message}"));
            }
            let _ = req.send_copy(self.response(ok, &message));
        }
        Ok(stop)
    }

    /// The answer to a ctl request: the mesh's status and `message`.
    pub(super) fn response(&self, ok: bool, message: &str) -> CtlResponse {
        let (processes, count) = self.sup.status(self.rec.fallback_ticks());
        CtlResponse {
            ok: ok as u32,
            count,
            tick: self.rec.received.saturating_sub(1),
            processes,
            motion: self.rec.motion(),
            message: ipc_types::put_str(message),
        }
    }
}

fn flat(r: Result<String, String>) -> (bool, String) {
    match r {
        Ok(m) => (true, m),
        Err(m) => (false, m),
    }
}
