//! `neuromesh ctl move | follow | hold` on the launcher's side: sent on to
//! the reference generator (`reference/motion`), answered when it has taken
//! it (or refused it), applied to the reference the figures are taken
//! against, recorded in events.log and on `mesh/events`.

use anyhow::{bail, Context};
use ipc_types::iceoryx2::active_request::ActiveRequest;
use ipc_types::mesh::Ipc;
use ipc_types::{ctl_command, event_kind, setpoint_flags, CtlRequest, CtlResponse, MotionReply, MotionRequest};

use super::{Forwarded, Launcher};

/// A `ctl move | follow | hold` waiting for the reference generator's
/// answer, with the plant's latest tick when the launcher took it.
pub(super) type PendingMotion = Forwarded<MotionRequest, MotionReply, u64>;

impl Launcher<'_> {
    /// Send a motion command on to the reference generator (one at a time);
    /// [`Launcher::serve_motion`] answers when it has.
    pub(super) fn forward_motion(
        &mut self,
        req: ActiveRequest<Ipc, CtlRequest, (), CtlResponse, ()>,
        r: &CtlRequest,
    ) -> anyhow::Result<()> {
        let what = describe_motion(&r.motion);
        if self.motion.is_some() {
            let _ = req.send_copy(
                self.response(false, &format!("{what} refused: another motion command is being applied; try again")),
            );
            return Ok(());
        }
        match self.watch.motion.send_copy(r.motion) {
            Ok(reply) => {
                let _ = self.watch.nudge.notify();
                self.motion = Some(PendingMotion::new(req, reply, what, self.rec.tick()));
            }
            Err(e) => {
                let _ = req.send_copy(
                    self.response(false, &format!("{what} refused: cannot reach the reference generator: {e:?}")),
                );
            }
        }
        Ok(())
    }

    /// The reference generator's answer to the pending motion command, if
    /// it came: an accepted command is applied to the recorded reference,
    /// logged and published on mesh/events; either way ctl hears of it.
    pub(super) fn serve_motion(&mut self) -> anyhow::Result<()> {
        let Some((p, answer)) = Forwarded::done(&mut self.motion, "reference/motion")? else { return Ok(()) };
        let (ok, message) = match answer {
            None => (false, format!("{} refused: the reference generator did not answer within 5 s", p.what)),
            Some(a) if a.ok == 0 => (false, format!("{} refused: {}", p.what, ipc_types::get_str(&a.message))),
            Some(a) => match self.record_motion(&a) {
                Ok(()) => {
                    let t = |k: u64| k as f64 * self.rec.period();
                    let (start, end) = (a.start_tick, a.end_tick);
                    self.publish_at(start, event_kind::MOTION, 0, t(end));
                    // The first desired position it changes is start + 1's.
                    let latency = (start + 1).saturating_sub(p.about);
                    (
                        true,
                        format!(
                            "{}: starts at t = {:.3} s (tick {start}), ends at t = {:.3} s (tick {end}); \
                             changes the reference from tick {}, {latency} ticks after the launcher took it (tick {})",
                            p.what,
                            t(start),
                            t(end),
                            start + 1,
                            p.about
                        ),
                    )
                }
                // The generator follows it; the figures would not: stop rather than report a wrong MSE.
                Err(e) => {
                    bail!("{} accepted by the reference generator, but the launcher cannot apply it: {e}", p.what)
                }
            },
        };
        self.log.line(self.rec.time(), &format!("ctl: {message}"));
        let _ = p.ctl.send_copy(self.response(ok, &message));
        Ok(())
    }

    /// A command starting at `start` came after the recorder took that
    /// tick (the launcher held off the CPU past the command's few ticks of
    /// lead): those ticks' figures are against the older plan. Said in events.log.
    fn late_record(&mut self, start: u64, what: &str) {
        let recorded = self.rec.tick();
        if self.rec.received > 0 && recorded >= start {
            let line = format!(
                "{what} from tick {start} came after the recorder took tick {recorded}: the figures of those {} ticks are against the plan before it",
                recorded - start + 1
            );
            self.log.line(self.rec.time(), &line);
        }
    }

    /// Apply accepted command `a` (from the run's motion.json) to the reference the figures are taken against.
    fn record_motion(&mut self, a: &MotionReply) -> anyhow::Result<()> {
        self.late_record(a.start_tick, "a motion command");
        let file = nm_reference::motion_file(&self.resolved);
        let edits = nm_reference::read_edits(&file)?;
        let edit = edits.get(a.edit as usize).with_context(|| format!("{}: no command {}", file.display(), a.edit))?;
        self.rec.apply(edit, a.start_tick, a.end_tick).map_err(|e| anyhow::anyhow!(e))
    }
}

/// A setpoint stream's figures so far, for events.log.
#[derive(Debug, Default)]
pub(super) struct StreamLog {
    applied: u64,
    replaced: u64,
    /// Each applied setpoint's latency, ticks.
    latency: Vec<u64>,
}

impl Launcher<'_> {
    /// The streamed setpoints the reference generator applied
    /// (`reference/applied`): each applied to the reference the figures are
    /// taken against; a stream's first and its end logged with its figures.
    pub(super) fn serve_applied(&mut self) -> anyhow::Result<()> {
        while let Some(a) = self.watch.applied.receive().context("launcher: reference/applied")?.map(|a| *a) {
            let n = (a.count as usize).min(a.q.len());
            let to = a.q[..n].to_vec();
            let motion = nm_trajectory::Motion::Setpoint {
                to: to.clone(),
                velocity: a.velocity[..n].to_vec(),
                acceleration: a.acceleration[..n].to_vec(),
                duration: a.duration,
                stop: a.stop,
            };
            let edit = nm_trajectory::Edit { start_tick: a.start_tick, motion };
            self.late_record(a.start_tick, &format!("streamed setpoint {}", a.seq));
            self.rec.apply(&edit, a.start_tick, a.end_tick).map_err(|e| {
                anyhow::anyhow!(
                    "streamed setpoint {} applied by the reference generator, but the launcher cannot apply it: {e}",
                    a.seq
                )
            })?;
            let t = |k: u64| k as f64 * self.rec.period();
            if a.flags & setpoint_flags::FIRST != 0 {
                self.stream = StreamLog::default();
                self.log.line(
                    t(a.start_tick),
                    &format!(
                        "stream: first setpoint (seq {}) {to:?} applied from tick {}, {} ticks after the generator took it",
                        a.seq, a.start_tick, a.latency_ticks
                    ),
                );
                self.publish_at(a.start_tick, event_kind::MOTION, 0, t(a.end_tick));
            }
            let s = &mut self.stream;
            s.applied += 1;
            s.replaced += u64::from(a.coalesced);
            s.latency.push(a.latency_ticks);
            if a.flags & setpoint_flags::END != 0 {
                let mut l = std::mem::take(&mut s.latency);
                l.sort_unstable();
                let (p50, max) = (l.get(l.len() / 2).copied().unwrap_or(0), l.last().copied().unwrap_or(0));
                let line = format!(
                    "stream: ended (seq {}): {} setpoints applied, {} replaced by a newer one first; \
                     latency p50 {p50}, max {max} ticks; at rest at {to:?} from tick {} (t = {:.3} s)",
                    a.seq,
                    s.applied,
                    s.replaced,
                    a.end_tick,
                    t(a.end_tick)
                );
                self.log.line(t(a.start_tick), &line);
            }
        }
        Ok(())
    }
}

/// A motion command in words, for ctl and events.log.
fn describe_motion(m: &MotionRequest) -> String {
    match m.command {
        ctl_command::MOVE => {
            let to: Vec<String> = m.to[..(m.count as usize).min(m.to.len())].iter().map(|q| q.to_string()).collect();
            format!("move to [{}] over {} s", to.join(", "), m.duration)
        }
        ctl_command::FOLLOW => format!("follow {} (blend {} s)", ipc_types::get_str(&m.path), m.duration),
        _ => format!("hold (come to rest over {} s)", nm_reference::hold_duration(m.duration)),
    }
}
