//! Motion commands (`neuromesh ctl move | follow | hold`, forwarded by the
//! launcher on `reference/motion`). In realtime each is applied to the
//! reference from [`REVISION_AHEAD`] ticks after the plant's latest tick,
//! and the windows already out that it changes are sent again with the
//! next revision; in lockstep (the plant runs as fast as the controllers,
//! ahead of any wall-clock command) from the first tick no window is out
//! for. Either way the new plan leaves the old one's position, velocity and
//! acceleration at its start. Accepted commands are kept in the run's
//! `motion.json`, with the tick each arrived at and its latency (the
//! launcher applies the same ones to the reference it takes the figures
//! against; a restarted generator replays them).

use std::path::{Path, PathBuf};

use anyhow::Context;
use ipc_types::iceoryx2::port::{notifier::Notifier, server::Server};
use ipc_types::mesh::{Ipc, REVISION_AHEAD, REVISION_GAP};
use ipc_types::{ctl_command, get_str, put_str, Mesh, MotionReply, MotionRequest};
use nm_config::Launch;
use nm_trajectory::{Edit, Limits, Motion, Trajectory};

/// `neuromesh ctl hold` without `--duration`: come to rest over this long (s).
pub const HOLD_DEFAULT_S: f64 = 1.0;

/// How long a hold asked for `requested` s takes (0: not given, the default).
pub fn hold_duration(requested: f64) -> f64 {
    if requested == 0.0 {
        HOLD_DEFAULT_S
    } else {
        requested
    }
}

/// The run's accepted motion commands, beside its resolved launch file.
pub fn motion_file(resolved_launch: &Path) -> PathBuf {
    resolved_launch.parent().unwrap_or(Path::new(".")).join("motion.json")
}

/// A motion command as `motion.json` keeps it: the edit, and when it came.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Accepted {
    #[serde(flatten)]
    pub edit: Edit,
    /// The plant's latest tick the generator had seen when it took the command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arrival_tick: Option<u64>,
    /// Ticks from `arrival_tick` to the first tick whose desired position
    /// the command changes (`start_tick` + 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_ticks: Option<u64>,
}

/// The accepted motion commands of a run, in order, with when each came
/// (none if the file is absent).
pub fn read_accepted(file: &Path) -> anyhow::Result<Vec<Accepted>> {
    match std::fs::read_to_string(file) {
        Ok(text) => {
            serde_json::from_str(&text).with_context(|| format!("{}: not a list of motion commands", file.display()))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(vec![]),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", file.display())),
    }
}

/// The accepted motion commands of a run, in order (none if the file is absent).
pub fn read_edits(file: &Path) -> anyhow::Result<Vec<Edit>> {
    Ok(read_accepted(file)?.into_iter().map(|a| a.edit).collect())
}

/// The reference a run has followed so far: the launch file's with every
/// accepted command of its `motion.json` applied (the logger's view; the
/// launcher applies them one by one as they are accepted).
pub fn followed(launch: &Launch, resolved: &Path) -> anyhow::Result<Trajectory> {
    let (mut tr, limits) = (launch.trajectory(), launch.limits());
    let file = motion_file(resolved);
    for edit in read_edits(&file)? {
        tr = tr.with(&edit, launch.run.period, &limits).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?.0;
    }
    Ok(tr)
}

/// Where the mesh is when commands come.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct At {
    /// The first tick no window has been published for.
    pub first_free: u64,
    /// The plant's latest tick seen, if it has started.
    pub plant: Option<u64>,
    /// Realtime: windows already out may be revised.
    pub revise: bool,
}

/// The generator's side of `reference/motion`.
pub struct Motions {
    server: Server<Ipc, MotionRequest, (), MotionReply, ()>,
    /// `plant/tick`: wakes the launcher for an answer.
    nudge: Notifier<Ipc>,
    file: PathBuf,
    edits: Vec<Accepted>,
    limits: Vec<Limits>,
    period: f64,
    /// No command may start at or after this tick (the run's end).
    ticks: u64,
}

impl Motions {
    /// Serve `reference/motion`. A fresh run starts with no commands (an
    /// earlier run's file in the same directory is removed); `resume`
    /// replays the run's accepted ones onto `tr`.
    pub fn open(
        mesh: &Mesh,
        launch: &Launch,
        resolved: &Path,
        resume: bool,
        tr: &mut Trajectory,
    ) -> anyhow::Result<Self> {
        let server = mesh.motion()?.server_builder().create().context("reference: reference/motion")?;
        let file = motion_file(resolved);
        let mut m = Self {
            server,
            nudge: mesh.plant_tick()?.notifier_builder().create().context("reference: plant/tick")?,
            file,
            edits: vec![],
            limits: launch.limits(),
            period: launch.run.period,
            ticks: launch.ticks(),
        };
        if resume {
            for a in read_accepted(&m.file)? {
                let (next, _) = tr
                    .with(&a.edit, m.period, &m.limits)
                    .map_err(|e| anyhow::anyhow!("{}: replaying a motion command: {e}", m.file.display()))?;
                *tr = next;
                m.edits.push(a);
            }
        } else if m.file.exists() {
            std::fs::remove_file(&m.file).with_context(|| format!("cannot remove {}", m.file.display()))?;
        }
        Ok(m)
    }

    /// Answer every waiting request. Accepted commands replace `tr`; their
    /// start ticks are returned, in order (the windows from each start − 1
    /// on that are out must go again).
    pub fn serve(&mut self, tr: &mut Trajectory, at: At) -> anyhow::Result<Vec<u64>> {
        let mut starts = vec![];
        let mut answered = false;
        while let Some(req) = self.server.receive().context("reference: reference/motion")? {
            answered = true;
            let r = *req.payload();
            let reply = match self.accept(&r, tr, at) {
                Ok(reply) => {
                    starts.push(reply.start_tick);
                    reply
                }
                Err(why) => MotionReply { ok: 0, edit: 0, start_tick: 0, end_tick: 0, message: put_str(&why) },
            };
            let _ = req.send_copy(reply);
        }
        if answered {
            // The launcher takes the answer at once, not at its next wake-up.
            let _ = self.nudge.notify();
        }
        Ok(starts)
    }

    fn accept(&mut self, r: &MotionRequest, tr: &mut Trajectory, at: At) -> Result<MotionReply, String> {
        let start_tick = start_tick(at, self.edits.last().map(|a| a.edit.start_tick));
        if start_tick >= self.ticks {
            return Err(format!(
                "the run ends at t = {:.3} s, before the command could start",
                self.ticks as f64 * self.period
            ));
        }
        let edit = Edit { start_tick, motion: to_motion(r, tr.joints())? };
        let (next, end) = tr.with(&edit, self.period, &self.limits)?;
        let latency_ticks = at.plant.map(|k| (start_tick + 1).saturating_sub(k));
        self.edits.push(Accepted { edit, arrival_tick: at.plant, latency_ticks });
        if let Err(e) = self.write() {
            self.edits.pop();
            return Err(format!("cannot record the command: {e}"));
        }
        *tr = next;
        let end_tick = (end / self.period).round() as u64;
        Ok(MotionReply { ok: 1, edit: self.edits.len() as u32 - 1, start_tick, end_tick, message: put_str("") })
    }

    /// Write `motion.json` whole (a temporary file renamed over it).
    fn write(&self) -> std::io::Result<()> {
        let tmp = self.file.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&self.edits)? + "\n")?;
        std::fs::rename(&tmp, &self.file)
    }
}

/// The tick a command taken now starts at: in realtime REVISION_AHEAD after
/// the plant (and REVISION_GAP after the last command's start,
/// `last_start`, so one revision's windows are in before the next); else,
/// and never later than, the first tick no window is out for + 1 (windows
/// up to first_free − 1 reach x_d(first_free + 1), which a command starting
/// there leaves as it was: it changes the reference after its start only).
fn start_tick(at: At, last_start: Option<u64>) -> u64 {
    let fresh = at.first_free + 1;
    match at.plant.filter(|_| at.revise) {
        Some(k) => (k + REVISION_AHEAD).max(last_start.map_or(0, |s| s + REVISION_GAP)).min(fresh),
        None => fresh,
    }
}

/// The motion a request asks for; a FOLLOW's waypoint file is read here.
fn to_motion(r: &MotionRequest, n: usize) -> Result<Motion, String> {
    match r.command {
        ctl_command::MOVE => {
            Ok(Motion::Move { to: r.to[..(r.count as usize).min(r.to.len())].to_vec(), duration: r.duration })
        }
        ctl_command::HOLD => Ok(Motion::Hold { duration: hold_duration(r.duration) }),
        ctl_command::FOLLOW => {
            let path = get_str(&r.path);
            let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {path}: {e}"))?;
            let (mut points, _) =
                nm_config::parse_csv(&text, n).map_err(|(line, m)| format!("{path}: line {line}: {m}"))?;
            // The first row is reached after the blend; the others keep their spacing.
            let t0 = points[0].t;
            for p in &mut points {
                p.t = r.duration + (p.t - t0);
            }
            Ok(Motion::Follow { points })
        }
        other => Err(format!("not a motion command: {other}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_starts_a_few_ticks_after_the_plant_in_realtime_and_after_the_windows_out_in_lockstep() {
        let at = |plant, revise| At { first_free: 1000, plant, revise };
        assert_eq!(start_tick(at(Some(800), true), None), 800 + REVISION_AHEAD);
        // Two commands close together: the second one REVISION_GAP after the first.
        assert_eq!(start_tick(at(Some(801), true), Some(803)), 803 + REVISION_GAP);
        assert_eq!(start_tick(at(Some(900), true), Some(803)), 900 + REVISION_AHEAD);
        // The lead short (a resumed generator): nothing out to revise that far.
        assert_eq!(start_tick(at(Some(999), true), None), 1001);
        // Lockstep, or no plant yet: after what is out.
        assert_eq!(start_tick(at(Some(800), false), None), 1001);
        assert_eq!(start_tick(at(None, true), None), 1001);
    }

    #[test]
    fn motion_json_keeps_when_a_command_came_and_reads_the_files_of_before() {
        let a = Accepted {
            edit: Edit { start_tick: 803, motion: Motion::Hold { duration: 1.0 } },
            arrival_tick: Some(800),
            latency_ticks: Some(4),
        };
        let text = serde_json::to_string(&vec![a.clone()]).unwrap();
        assert_eq!(serde_json::from_str::<Vec<Accepted>>(&text).unwrap(), vec![a]);
        let old = r#"[{"start_tick": 12, "kind": "hold", "duration": 1.0}]"#;
        let read: Vec<Accepted> = serde_json::from_str(old).unwrap();
        assert_eq!((read[0].edit.start_tick, read[0].arrival_tick), (12, None));
    }
}
