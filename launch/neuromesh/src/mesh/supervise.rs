//! The launcher as supervisor: every mesh process with its restart policy,
//! state, restarts and last fault; exits noticed, restarts scheduled with
//! back-off, kills and restarts on command.

use std::path::PathBuf;

use ipc_types::{gains_state, process_state, put_str, ProcessStatus, MAX_PROCESSES};
use nm_config::{Launch, Restart, RestartPolicy};
use nm_control::Gain;
use nm_runtime::monotonic_ns;

use super::children::{describe, spawn, MeshChild};

/// One supervised process.
pub struct Proc {
    /// "gateway", "reference", "joint 3".
    pub name: String,
    /// Its `neuromesh` subcommand.
    kind: &'static str,
    /// 1-based joint of a controller, 0 otherwise.
    pub joint: u32,
    extra: Vec<String>,
    policy: Restart,
    pub child: Option<MeshChild>,
    pub state: u32,
    pub restarts: u32,
    pub last_fault: String,
    /// It has announced itself on mesh/ready since its last start.
    pub ready: bool,
    restart_at: Option<u64>,
    backoff: f64,
    started_ns: u64,
    /// A controller's gains changed by `ctl set` (in the order first set):
    /// passed to it at every (re)start (`--gain KEY=VALUE`).
    pub gains: Vec<(Gain, f64)>,
    /// The gains of `gains` the running process said it has in force.
    in_force: Vec<Gain>,
    /// Its end is this host's end of the run (the gateway; on a controller's
    /// host of a mesh across hosts, the bridge).
    ends_run: bool,
    /// A mesh across hosts: the host it runs on (status shows it).
    pub host: Option<String>,
    /// A controller on another host: shown, never started here (its host's
    /// launcher supervises it).
    pub remote: bool,
    /// A remote controller's link lost since (ns).
    lost_since: Option<u64>,
}

/// This launcher's share of a mesh across hosts (docs/distributed.md).
#[derive(Debug, Clone)]
pub struct HostShare {
    /// This host's name in `[hosts]`.
    pub host: String,
    /// The mesh's name across hosts (the Zenoh keys).
    pub key: String,
    /// This is the gateway's host.
    pub gateway: bool,
}

/// A process up this long is stable again: its next restart waits the initial back-off.
const STABLE_NS: u64 = 10_000_000_000;

/// The restart rules, apart from the process and the clock (so they are
/// tested in-process). A process its policy wants back exited, up `up_ns`
/// since its last start and restarted `restarts` times so far; `backoff` is
/// its back-off (s). Returns the wait before its restart (s), `backoff` moved
/// on to the next one's, or None once `restarts` has reached the limit. Up
/// over [`STABLE_NS`], it waits the initial back-off again.
fn restart_wait(policy: &Restart, restarts: u32, up_ns: u64, backoff: &mut f64) -> Option<f64> {
    if restarts >= policy.limit {
        return None;
    }
    if up_ns > STABLE_NS {
        *backoff = policy.backoff;
    }
    let wait = *backoff;
    *backoff = doubled(wait, policy);
    Some(wait)
}

/// The back-off after `b`: twice as long, up to `max_backoff`.
fn doubled(b: f64, policy: &Restart) -> f64 {
    (b * 2.0).min(policy.max_backoff).max(policy.backoff)
}

/// What the supervisor saw happen.
pub enum Happening {
    /// The gateway finished its run (Ok) or failed (Err: its exit).
    GatewayEnded(Result<(), String>),
    /// A process exited; `restart_in` is Some(seconds) if it will be started again.
    Exited { name: String, joint: u32, fault: String, restart_in: Option<f64> },
    /// A process was started again.
    Restarted { name: String, joint: u32, pid: u32, restarts: u32 },
    /// A process that must not be lost is gone for good.
    Fatal(String),
}

pub struct Supervisor {
    pub procs: Vec<Proc>,
    mesh: String,
    launch: PathBuf,
}

impl Supervisor {
    /// This host's processes, in start order. One host: gateway, reference,
    /// joints. The gateway's host of a mesh across hosts: gateway, reference,
    /// the joints placed here, the bridge. Another host: the bridge, the
    /// joints placed here.
    pub fn new(launch: &Launch, mesh: &str, resolved: PathBuf, snapshots: PathBuf, share: Option<&HostShare>) -> Self {
        let never = Restart { policy: RestartPolicy::Never, ..Restart::default() };
        let bridge = |s: &HostShare, policy| {
            let extra = vec!["--host".into(), s.host.clone(), "--key".into(), s.key.clone()];
            Proc::new("bridge", "bridge", 0, extra, policy)
        };
        let mut procs = Vec::new();
        match share {
            Some(s) if !s.gateway => procs.push(Proc { ends_run: true, ..bridge(s, never) }),
            _ => {
                procs.push(Proc { ends_run: true, ..Proc::new("gateway", "gateway", 0, vec![], never) });
                procs.push(Proc::new("reference", "reference", 0, vec![], launch.supervise.reference));
            }
        }
        let mut remote = Vec::new();
        for j in 1..=launch.joint.len() as u32 {
            let extra = vec!["--joint".into(), j.to_string(), "--snapshots".into(), snapshots.display().to_string()];
            let p = Proc::new(&format!("joint {j}"), "joint", j, extra, launch.joint_restart(j as usize - 1));
            match share {
                Some(s) if launch.joint_host(j as usize - 1) != Some(s.host.as_str()) => {
                    // On the gateway's host the remote joints are listed, by their host.
                    if s.gateway {
                        let host = launch.joint_host(j as usize - 1).map(str::to_string);
                        remote.push(Proc { remote: true, host, state: process_state::STARTING, ..p });
                    }
                }
                _ => procs.push(p),
            }
        }
        if let Some(s) = share.filter(|s| s.gateway) {
            // Restarted like the reference: while it is down the remote joints are on their fallbacks.
            procs.push(bridge(s, launch.supervise.reference));
        }
        for p in procs.iter_mut() {
            p.host = share.map(|s| s.host.clone());
        }
        procs.extend(remote);
        Self { procs, mesh: mesh.to_string(), launch: resolved }
    }

    /// Start process `i` (first start or restart); a remote one is not (0).
    pub fn start(&mut self, i: usize, resume: bool) -> anyhow::Result<u32> {
        let p = &mut self.procs[i];
        if p.remote {
            return Ok(0);
        }
        let mut extra = p.extra.clone();
        if resume && p.kind == "reference" {
            extra.push("--resume".into());
        }
        for (g, v) in &p.gains {
            // f64's Display is the shortest text that parses back to the same value.
            extra.extend(["--gain".to_string(), format!("{g}={v}")]);
        }
        p.in_force.clear();
        let child = spawn(&p.name, p.kind, &self.mesh, &self.launch, &extra)?;
        let pid = child.pid();
        (p.child, p.state, p.ready, p.restart_at) = (Some(child), process_state::STARTING, false, None);
        p.started_ns = monotonic_ns();
        Ok(pid)
    }

    /// Extra command-line arguments of the gateway (the virtual device's tty).
    pub fn gateway_args(&mut self, extra: Vec<String>) {
        self.procs[0].extra.extend(extra);
    }

    /// Mark the process with `pid` as up.
    pub fn mark_ready(&mut self, pid: u32) {
        for p in &mut self.procs {
            if p.child.as_ref().is_some_and(|c| c.pid() == pid) {
                (p.ready, p.state) = (true, process_state::RUNNING);
            }
        }
    }

    /// The controller process of a joint.
    pub fn joint(&mut self, joint: u32) -> Option<&mut Proc> {
        self.procs.iter_mut().find(|p| p.joint == joint && joint > 0)
    }

    /// The controller process of a joint, to look at.
    pub fn joint_ref(&self, joint: u32) -> Option<&Proc> {
        self.procs.iter().find(|p| p.joint == joint && joint > 0)
    }

    /// The running controller of `joint` took `gain = value` (`ctl set`):
    /// pass it at every later start.
    pub fn gain_changed(&mut self, joint: u32, gain: Gain, value: f64) {
        let Some(p) = self.joint(joint) else { return };
        match p.gains.iter_mut().find(|(g, _)| *g == gain) {
            Some(e) => e.1 = value,
            None => p.gains.push((gain, value)),
        }
        if !p.in_force.contains(&gain) {
            p.in_force.push(gain);
        }
    }

    /// The (re)started controller of `joint` says it was built with `gain = value`.
    pub fn gain_restored(&mut self, joint: u32, gain: Gain, value: f64) {
        let Some(p) = self.joint(joint) else { return };
        if p.gains.contains(&(gain, value)) && !p.in_force.contains(&gain) {
            p.in_force.push(gain);
        }
    }

    /// Notice exits and carry out due restarts. `t` is the plant time (s).
    pub fn poll(&mut self, t: f64) -> Vec<Happening> {
        let mut out = Vec::new();
        let now = monotonic_ns();
        for i in 0..self.procs.len() {
            if let Some(h) = self.remote_given_up(&self.procs[i], now) {
                self.procs[i].lost_since = None;
                out.push(h);
            }
            if let Some(h) = self.notice_exit(i, t, now) {
                out.push(h);
            }
            if self.procs[i].restart_at.is_some_and(|at| now >= at) {
                self.procs[i].restarts += 1;
                match self.start(i, true) {
                    Ok(pid) => {
                        let p = &self.procs[i];
                        out.push(Happening::Restarted {
                            name: p.name.clone(),
                            joint: p.joint,
                            pid,
                            restarts: p.restarts,
                        });
                    }
                    Err(e) => out.push(Happening::Fatal(format!("{}: cannot restart: {e:#}", self.procs[i].name))),
                }
            }
        }
        out
    }

    fn notice_exit(&mut self, i: usize, t: f64, now: u64) -> Option<Happening> {
        let p = &mut self.procs[i];
        let status = p.child.as_mut()?.poll()?;
        p.child = None;
        if p.ends_run {
            p.state = process_state::STOPPED;
            return Some(Happening::GatewayEnded(if status.success() { Ok(()) } else { Err(describe(status)) }));
        }
        let failed = !status.success();
        if failed {
            p.last_fault = format!("{} at t = {t:.3} s", describe(status));
        }
        let wanted = match p.policy.policy {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => failed,
            RestartPolicy::Always => true,
        };
        if !failed && !wanted {
            p.state = process_state::STOPPED; // a clean end (after the last tick)
            return None;
        }
        let up_ns = now.saturating_sub(p.started_ns);
        let wait = if wanted { restart_wait(&p.policy, p.restarts, up_ns, &mut p.backoff) } else { None };
        let Some(wait) = wait else {
            p.state = process_state::STOPPED;
            let why = if wanted {
                format!("restart limit {} reached", p.policy.limit)
            } else {
                "restart policy never".to_string()
            };
            return Some(Happening::Fatal(format!("{} stopped ({}): {why}", p.name, p.last_fault)));
        };
        p.restart_at = Some(now + (wait * 1e9) as u64);
        p.state = process_state::BACKOFF;
        Some(Happening::Exited {
            name: p.name.clone(),
            joint: p.joint,
            fault: p.last_fault.clone(),
            restart_in: Some(wait),
        })
    }

    /// A remote joint's link came up or went down (its host's bridge seen or lost).
    pub fn remote_link(&mut self, host: &str, up: bool) {
        let now = monotonic_ns();
        for p in self.procs.iter_mut().filter(|p| p.remote && p.host.as_deref() == Some(host)) {
            (p.state, p.ready) = (if up { process_state::RUNNING } else { process_state::BACKOFF }, up);
            if up {
                p.lost_since = None;
            } else {
                p.last_fault = format!("link to host {host} lost");
                p.lost_since.get_or_insert(now);
                p.restarts += 1;
            }
        }
    }

    /// A remote controller whose link has stayed down past what its restart
    /// policy allows a failed controller (never: at once; otherwise the sum of
    /// its back-offs up to its restart limit) ends the run, as a local one
    /// out of restarts would.
    fn remote_given_up(&self, p: &Proc, now: u64) -> Option<Happening> {
        let since = p.lost_since?;
        let host = p.host.as_deref().unwrap_or("?");
        let r = &p.policy;
        let budget = match r.policy {
            RestartPolicy::Never => 0.0,
            _ => (0..r.limit).fold((0.0, r.backoff), |(t, b), _| (t + b, doubled(b, r))).0,
        };
        let lost = (now - since) as f64 * 1e-9;
        (lost >= budget || p.restarts > r.limit).then(|| {
            Happening::Fatal(format!(
                "{} on host {host}: its link has been down {lost:.1} s, past what its restart policy ({}, limit {}) allows",
                p.name,
                match r.policy {
                    RestartPolicy::Never => "never",
                    RestartPolicy::OnFailure => "on-failure",
                    RestartPolicy::Always => "always",
                },
                r.limit
            ))
        })
    }

    /// Refuse to act here on a controller another host's launcher supervises.
    fn local(&mut self, joint: u32) -> Result<&mut Proc, String> {
        let mesh = self.mesh.clone();
        let p = self.joint(joint).ok_or_else(|| format!("there is no joint {joint}"))?;
        match (&p.host, p.remote) {
            (Some(h), true) => {
                let there = mesh.rsplit_once('-').map_or(mesh.as_str(), |(k, _)| k);
                Err(format!("joint {joint} runs on host {h}, whose launcher supervises it: `neuromesh ctl --mesh {there}-{h} …` there"))
            }
            _ => Ok(p),
        }
    }

    /// SIGKILL a joint's controller (as a crash would); the policy decides what follows.
    pub fn kill(&mut self, joint: u32) -> Result<String, String> {
        let p = self.local(joint)?;
        let Some(child) = p.child.as_ref() else { return Err(format!("{} is not running", p.name)) };
        if !p.ready {
            // A process killed while it creates its iceoryx2 node can leave files no cleanup removes.
            return Err(format!("{} is still starting; try again when it is running", p.name));
        }
        child.signal(libc::SIGKILL);
        Ok(format!("{} (pid {}) killed", p.name, child.pid()))
    }

    /// Restart a joint's controller now: SIGTERM, then start it again at once.
    pub fn restart(&mut self, joint: u32) -> Result<String, String> {
        let p = self.local(joint)?;
        if p.child.as_ref().is_some_and(|_| !p.ready) {
            return Err(format!("{} is still starting; try again when it is running", p.name));
        }
        if let Some(mut child) = p.child.take() {
            child.signal(libc::SIGTERM);
            let _ = child.child.wait();
        }
        p.restarts += 1;
        p.restart_at = None;
        let i = self.procs.iter().position(|q| q.joint == joint).expect("found above");
        let pid = self.start(i, true).map_err(|e| format!("{e:#}"))?;
        Ok(format!("joint {joint} restarted (pid {pid})"))
    }

    /// Every process's status, for `neuromesh ctl status`.
    pub fn status(&self, fallback_ticks: &[u64]) -> ([ProcessStatus; MAX_PROCESSES], u32) {
        let mut out = [ProcessStatus::EMPTY; MAX_PROCESSES];
        for (o, p) in out.iter_mut().zip(&self.procs) {
            let name = match &p.host {
                Some(h) => format!("{} @{h}", p.name),
                None => p.name.clone(),
            };
            *o = ProcessStatus {
                name: put_str(&name),
                state: p.state,
                pid: p.child.as_ref().map_or(0, |c| c.pid()),
                restarts: p.restarts,
                joint: p.joint,
                fallback_ticks: if p.joint > 0 {
                    fallback_ticks.get(p.joint as usize - 1).copied().unwrap_or(0)
                } else {
                    0
                },
                last_fault: put_str(&p.last_fault),
                gains_state: match p.gains.len() {
                    0 => gains_state::LAUNCH_FILE,
                    n if p.in_force.len() == n => gains_state::IN_FORCE,
                    _ => gains_state::PENDING,
                },
                _reserved: 0,
                gains: put_str(&p.gains.iter().map(|(g, v)| format!("{g} = {v}")).collect::<Vec<_>>().join(", ")),
            };
        }
        (out, self.procs.len().min(MAX_PROCESSES) as u32)
    }

    /// Restarts per joint (0-based) of the `joints` of the mesh, for
    /// results.json (0 for a joint whose controller runs on another host).
    pub fn joint_restarts(&self, joints: usize) -> Vec<u32> {
        (1..=joints as u32).map(|j| self.joint_ref(j).map_or(0, |p| p.restarts)).collect()
    }

    /// The children still to be stopped at the end.
    pub fn children(&mut self) -> Vec<&mut MeshChild> {
        self.procs.iter_mut().filter_map(|p| p.child.as_mut()).collect()
    }

    /// No more restarts: the run is ending.
    pub fn ending(&mut self) {
        for p in &mut self.procs {
            p.restart_at = None;
            p.policy.policy = RestartPolicy::Never;
        }
    }
}

impl Proc {
    fn new(name: &str, kind: &'static str, joint: u32, extra: Vec<String>, policy: Restart) -> Self {
        Self {
            name: name.to_string(),
            kind,
            joint,
            extra,
            policy,
            child: None,
            state: process_state::STOPPED,
            restarts: 0,
            last_fault: String::new(),
            ready: false,
            restart_at: None,
            backoff: policy.backoff,
            started_ns: 0,
            gains: Vec::new(),
            in_force: Vec::new(),
            ends_run: false,
            host: None,
            remote: false,
            lost_since: None,
        }
    }
}

#[cfg(test)]
mod tests;
