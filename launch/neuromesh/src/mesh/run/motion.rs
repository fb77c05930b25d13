//! `neuromesh ctl move | follow | hold` on the launcher's side: sent on to
//! the reference generator (`reference/motion`), answered when it has taken
//! it (or refused it), applied to the reference the figures are taken
//! against, recorded in events.log and on `mesh/events`.

use anyhow::{bail, Context};
use ipc_types::iceoryx2::active_request::ActiveRequest;
use ipc_types::mesh::Ipc;
use ipc_types::{ctl_command, event_kind, CtlRequest, CtlResponse, MotionReply, MotionRequest};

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

    /// Apply accepted command `a` (from the run's motion.json) to the reference the figures are taken against.
    fn record_motion(&mut self, a: &MotionReply) -> anyhow::Result<()> {
        let file = nm_reference::motion_file(&self.resolved);
        let edits = nm_reference::read_edits(&file)?;
        let edit = edits.get(a.edit as usize).with_context(|| format!("{}: no command {}", file.display(), a.edit))?;
        self.rec.apply(edit, a.start_tick, a.end_tick).map_err(|e| anyhow::anyhow!(e))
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
