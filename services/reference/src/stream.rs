//! Streamed setpoints (`reference/setpoints`: `neuromesh ctl stream`,
//! `examples/python/stream_setpoints.py`): at any rate, with any jitter,
//! the newest setpoint is turned into a motion from the reference's
//! position, velocity and acceleration to where the stream will be, with
//! its velocity, then to rest, inside the joints' limits
//! ([`crate::motion::setpoint_move`]). The stream's velocity and a
//! setpoint's age come from the setpoints' own times: the arrival jitter
//! does not reach the reference.
//! In realtime one is applied at most every REVISION_GAP ticks (those that
//! came between are replaced by the newest: counted as coalesced); each
//! applied one goes out on `reference/applied` for the launcher.

use anyhow::Context;
use ipc_types::iceoryx2::port::{publisher::Publisher, subscriber::Subscriber};
use ipc_types::mesh::{Ipc, REVISION_AHEAD, REVISION_GAP};
use ipc_types::{setpoint_flags, Mesh, Setpoint, SetpointApplied};
use nm_trajectory::Trajectory;

use crate::motion::{At, Motions, StreamTarget};

/// A stream is new when no setpoint came for this long, ns.
const NEW_STREAM_NS: u64 = 1_000_000_000;

/// A stream's velocity over an interval between two setpoints, and the
/// interval's middle (the setpoints' own time).
type Velocity = (f64, Vec<f64>);

/// The generator's side of `reference/setpoints`.
pub struct Stream {
    setpoints: Subscriber<Ipc, Setpoint, ()>,
    applied: Publisher<Ipc, SetpointApplied, ()>,
    joints: usize,
    period: f64,
    /// The newest setpoint not yet applied, its velocity and acceleration,
    /// and how many it replaced.
    pending: Option<(Setpoint, Vec<f64>, Vec<f64>)>,
    replaced: u32,
    /// The last setpoint received and its velocity (the next's velocity
    /// and acceleration are taken against them).
    previous: Option<(Setpoint, Option<Velocity>)>,
    /// The least (arrival − client's time) of the stream, s: the client's
    /// clock on the generator's, as of the least delayed setpoint.
    offset: f64,
    /// When the last setpoint came (monotonic ns), for FIRST.
    last_came_ns: Option<u64>,
    first_pending: bool,
    /// Setpoints refused so far (said on standard error, the first of each run of them).
    refused: u64,
}

impl Stream {
    pub fn open(mesh: &Mesh, joints: usize, period: f64) -> anyhow::Result<Self> {
        let ctx = "reference: reference/setpoints, reference/applied";
        Ok(Self {
            setpoints: mesh.setpoints()?.subscriber_builder().create().context(ctx)?,
            applied: mesh.applied()?.publisher_builder().create().context(ctx)?,
            joints,
            period,
            pending: None,
            replaced: 0,
            previous: None,
            offset: f64::INFINITY,
            last_came_ns: None,
            first_pending: false,
            refused: 0,
        })
    }

    /// Take the setpoints that came; apply the newest if it may start now
    /// (in realtime: REVISION_GAP after the last command's start, so the
    /// controllers have taken the last revision). Its start tick, if applied.
    pub fn serve(&mut self, motions: &mut Motions, tr: &mut Trajectory, at: At) -> anyhow::Result<Option<u64>> {
        while let Some(s) = self.setpoints.receive().context("reference: reference/setpoints")?.map(|s| *s) {
            let now = nm_runtime::monotonic_ns();
            let new_stream = self.last_came_ns.is_none_or(|t| now - t > NEW_STREAM_NS)
                || self.previous.as_ref().is_none_or(|(p, _)| s.t <= p.t || p.count != s.count);
            if new_stream {
                self.first_pending |= self.last_came_ns.is_none_or(|t| now - t > NEW_STREAM_NS);
                self.previous = None;
                self.offset = f64::INFINITY;
            }
            self.last_came_ns = Some(now);
            self.offset = self.offset.min(now as f64 * 1e-9 - s.t);
            // Divided differences over the setpoints' own times: the
            // velocity of the last interval, the acceleration of the last two.
            let n = s.targets().len();
            let (velocity, acceleration) = match &self.previous {
                Some((p, before)) => {
                    // The velocity of the interval, at its middle.
                    let mid = (s.t + p.t) / 2.0;
                    let v: Vec<f64> =
                        s.targets().iter().zip(p.targets()).map(|(q, q0)| (q - q0) / (s.t - p.t)).collect();
                    let a = match before {
                        Some((mid0, v0)) => v.iter().zip(v0).map(|(v, v0)| (v - v0) / (mid - mid0)).collect(),
                        None => vec![0.0; n],
                    };
                    (Some((mid, v)), a)
                }
                None => (None, vec![0.0; n]),
            };
            if self.pending.is_some() {
                self.replaced += 1;
            }
            let v = velocity.as_ref().map_or_else(|| vec![0.0; n], |(_, v)| v.clone());
            // The stream's end is at rest: the reference comes to rest at it.
            self.pending = Some(match s.flags & setpoint_flags::END {
                0 => (s, v, acceleration),
                _ => (s, vec![0.0; n], vec![0.0; n]),
            });
            self.previous = Some((s, velocity));
        }
        let Some((sp, velocity, acceleration)) = self.pending.clone() else { return Ok(None) };
        if let (Some(k), true, Some(last)) = (at.plant, at.revise, motions.last_start()) {
            if k + REVISION_AHEAD < last + REVISION_GAP {
                return Ok(None); // the next wake-up; a newer setpoint may replace it
            }
        }
        self.pending = None;
        let replaced = std::mem::take(&mut self.replaced);
        if sp.count as usize != self.joints {
            return Ok(self.refuse(&sp, &format!("{} positions for a robot of {} joints", sp.count, self.joints)));
        }
        // Its age when the motion starts, REVISION_AHEAD ticks from now (lockstep: none).
        let age = match at.revise {
            true => {
                nm_runtime::monotonic_ns() as f64 * 1e-9 - (sp.t + self.offset) + (REVISION_AHEAD as f64) * self.period
            }
            false => 0.0,
        };
        let target = StreamTarget { q: sp.targets().to_vec(), velocity, acceleration, age: age.max(0.0) };
        match motions.apply_setpoint(tr, at, &target) {
            Ok(mut a) => {
                a.seq = sp.seq;
                a.coalesced = replaced;
                a.flags = sp.flags & setpoint_flags::END;
                if std::mem::take(&mut self.first_pending) {
                    a.flags |= setpoint_flags::FIRST;
                }
                self.refused = 0;
                self.applied.send_copy(a).context("reference: reference/applied")?;
                motions.nudge();
                Ok(Some(a.start_tick))
            }
            Err(why) => Ok(self.refuse(&sp, &why)),
        }
    }

    /// A setpoint the generator cannot follow changes nothing (the reference
    /// goes on to the last one applied); said once per run of refusals.
    fn refuse(&mut self, sp: &Setpoint, why: &str) -> Option<u64> {
        if self.refused == 0 {
            eprintln!("reference: streamed setpoint {} {:?} refused: {why}", sp.seq, sp.targets());
        }
        self.refused += 1;
        None
    }
}
