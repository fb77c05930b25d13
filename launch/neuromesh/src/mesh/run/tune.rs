//! `neuromesh ctl set JOINT KEY VALUE` on the launcher's side: checked
//! against the launch file's range checks, sent on to the joint's controller
//! (`joint/<i>/tune`), answered when the controller has taken it (or
//! refused it), recorded in events.log and on `mesh/events`; the gains in
//! force are passed to a restarted controller (docs/tuning.md).

use ipc_types::iceoryx2::active_request::ActiveRequest;
use ipc_types::mesh::Ipc;
use ipc_types::{event_kind, get_str, process_state, CtlRequest, CtlResponse, MeshEvent, TuneReply, TuneRequest};
use nm_control::Gain;

use super::{Forwarded, Launcher};

/// A `ctl set` waiting for the controller's answer.
pub(super) type PendingTune = Forwarded<TuneRequest, TuneReply, Change>;

/// The change a `ctl set` asks for.
pub(super) struct Change {
    joint: u32,
    gain: Gain,
    value: f64,
    /// The plant's tick as this launcher had seen it when it sent the change on.
    asked_at: u64,
}

impl Launcher<'_> {
    /// Check a `ctl set` and send it on to the joint's controller (one at a
    /// time); [`Launcher::serve_tune`] answers when the controller has. A
    /// refused one is answered at once and changes nothing.
    pub(super) fn forward_tune(&mut self, req: ActiveRequest<Ipc, CtlRequest, (), CtlResponse, ()>, r: &CtlRequest) {
        let (joint, key, value) = (r.joint, get_str(&r.tune.key), r.tune.value);
        let what = format!("set joint {joint} {key} {value}");
        let sent = self.check_tune(joint, &key, value).and_then(|gain| {
            let client = &self.watch.tune[joint as usize - 1];
            let reply = client
                .send_copy(TuneRequest::new(gain.name(), value))
                .map_err(|e| format!("cannot reach joint {joint}'s controller: {e:?}"))?;
            Ok((gain, reply))
        });
        match sent {
            Ok((gain, reply)) => {
                let asked_at = self.rec.tick();
                self.tune = Some(PendingTune::new(req, reply, what, Change { joint, gain, value, asked_at }))
            }
            Err(why) => {
                let message = format!("{what} refused: {why}");
                self.log.line(self.rec.time(), &format!("ctl: {message}"));
                let _ = req.send_copy(self.response(false, &message));
            }
        }
    }

    /// Whether `ctl set joint key value` may be sent: the joint exists and
    /// its controller runs, and the launch file with every change so far
    /// and this one passes the launch file's range checks. The gain if so.
    fn check_tune(&self, joint: u32, key: &str, value: f64) -> Result<Gain, String> {
        if self.tune.is_some() {
            return Err("another gain change is being applied; try again".into());
        }
        let joints = self.launch.joint.len();
        let p =
            self.sup.joint_ref(joint).ok_or_else(|| format!("there is no joint {joint} (the mesh has {joints})"))?;
        if let (true, Some(h)) = (p.remote, &p.host) {
            return Err(format!("joint {joint}'s controller runs on host {h}: set it there, on that host's mesh"));
        }
        if p.state != process_state::RUNNING || !p.ready {
            let state = match p.state {
                process_state::STARTING => "still starting; try again when it is running",
                process_state::BACKOFF => "not running (waiting to be restarted)",
                _ => "not running",
            };
            return Err(format!("{}'s controller is {state}", p.name));
        }
        let mut next = self.tuned.clone();
        next.set_gain(joint as usize - 1, key, value).map(|(gain, _)| gain)
    }

    /// The controller's answer to the pending `ctl set`, if it came: a
    /// taken change is recorded (the gains in force, passed to a restarted
    /// controller), logged with what changed and published on mesh/events;
    /// either way ctl hears of it.
    pub(super) fn serve_tune(&mut self) -> anyhow::Result<()> {
        let Some((p, answer)) = Forwarded::done(&mut self.tune, "joint tune")? else { return Ok(()) };
        let (ok, message) = match answer {
            None => {
                (false, format!("{} refused: joint {}'s controller did not answer within 5 s", p.what, p.about.joint))
            }
            Some(a) if a.ok == 0 => (false, format!("{} refused by the controller: {}", p.what, get_str(&a.message))),
            Some(a) => (true, self.gain_taken(&p, &a)),
        };
        if !ok {
            self.log.line(self.rec.time(), &format!("ctl: {message}"));
        }
        let _ = p.ctl.send_copy(self.response(ok, &message));
        Ok(())
    }

    /// Record a change the controller took; what ctl is told.
    fn gain_taken(&mut self, p: &PendingTune, a: &TuneReply) -> String {
        let p = &p.about;
        let j = p.joint as usize - 1;
        // Checked against the same launch a moment ago: it cannot fail now.
        if let Err(e) = self.tuned.set_gain(j, p.gain.name(), p.value) {
            self.log.line(self.rec.time(), &format!("joint {}: {} = {}: {e}", p.joint, p.gain, p.value));
        }
        self.sup.gain_changed(p.joint, p.gain, a.value);
        let t = a.tick as f64 * self.rec.period();
        let file = self.launch.gain(j, p.gain).map_or("-".into(), |v| v.to_string());
        self.log.line(
            t,
            &format!(
                "joint {}: {} changed from {} to {} by ctl set, from tick {} (launch.resolved.toml keeps the launch file's {file})",
                p.joint, p.gain, a.previous, a.value, a.tick
            ),
        );
        self.publish_detail(a.tick, event_kind::GAIN_CHANGED, p.joint, a.value, p.gain.code());
        format!(
            "joint {}: {} = {} from tick {} (t = {t:.4} s), was {}; sent on at tick {}",
            p.joint, p.gain, a.value, a.tick, a.previous, p.asked_at
        )
    }

    /// A (re)started controller says it was built with a changed gain: its
    /// line in events.log.
    pub(super) fn gain_restored(&mut self, e: &MeshEvent) -> String {
        let Some(gain) = Gain::from_code(e.detail) else {
            return format!("controller started with an unknown gain (code {}) = {}", e.detail, e.value);
        };
        self.sup.gain_restored(e.joint, gain, e.value);
        let file = self.launch.gain(e.joint as usize - 1, gain).map_or("-".into(), |v| v.to_string());
        format!("controller started with {gain} = {} (set by ctl; the launch file's is {file})", e.value)
    }
}
