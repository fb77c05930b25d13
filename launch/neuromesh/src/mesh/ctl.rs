//! `neuromesh ctl --mesh NAME status | kill J | restart J | stop | move |
//! follow | hold | stream | set J KEY VALUE`: talk to a running mesh's
//! launcher over the mesh's own control service (`stream` publishes on the
//! reference generator's `reference/setpoints`).

use std::time::Duration;

use anyhow::{bail, Context};
use ipc_types::{
    ctl_command, gains_state, get_str, process_state, CtlRequest, CtlResponse, Mesh, TuneRequest, MAX_JOINTS,
    MOTION_PATH_LEN, TUNE_KEY_LEN,
};

/// Arguments of `neuromesh ctl`.
#[derive(Debug, Clone, clap::Args)]
pub struct CtlArgs {
    /// The mesh name `neuromesh run` printed at start ("mesh: NAME").
    #[arg(long)]
    pub mesh: String,
    #[command(subcommand)]
    pub command: CtlCommand,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum CtlCommand {
    /// Every process with its state, pid, restarts, fallback ticks and last fault.
    Status,
    /// SIGKILL one joint's controller, as a crash would (its restart policy decides what follows).
    Kill { joint: u32 },
    /// Stop one joint's controller and start it again now (it resumes from its snapshot).
    Restart { joint: u32 },
    /// Stop the whole mesh (results are written).
    Stop,
    /// A minimum-jerk move of the reference from where it is (position,
    /// velocity and acceleration) to rest at a target; prints when it starts and ends.
    Move {
        /// Target of every joint, comma-separated (rad, or m for a prismatic joint), e.g. 0.5,-0.3.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
        to: Vec<f64>,
        /// How long the move takes, s.
        #[arg(long)]
        duration: f64,
        #[command(flatten)]
        wait: WaitArgs,
    },
    /// Follow a waypoint file (columns t,q1,…,qn, optionally dq1,…,dqn, as
    /// `[reference] file` takes): a smooth blend from where the reference is
    /// reaches its first row, then the rows follow at their times relative to it.
    Follow {
        /// The CSV file.
        file: std::path::PathBuf,
        /// How long the blend to the first row takes, s.
        #[arg(long, default_value_t = 1.0)]
        blend: f64,
        #[command(flatten)]
        wait: WaitArgs,
    },
    /// Bring the reference smoothly to rest (from its current velocity and acceleration).
    Hold {
        /// How long it takes to stop, s (default 1).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Stream joint-position setpoints: rows t,q1,…,qn (a header line and `#`
    /// comments are skipped), a file's sent at their times relative to its
    /// first row, standard input's (`-`) as they are read. The reference
    /// follows each to rest at it, smoothly and inside the joints' limits
    /// (docs/reference.md, "Streamed setpoints"); after the last row it
    /// comes to rest at it.
    Stream {
        /// The CSV file, or - for standard input.
        source: String,
    },
    /// Change a gain of a joint's running controller (docs/tuning.md):
    /// checked as the launch file is, taken before the controller's next
    /// step; prints the tick it took effect from. A restarted controller keeps it.
    Set {
        joint: u32,
        /// DNBC, DNBS: k1, k2, ekf1.q, ekf1.r, ekf1.eta, ekf2.q, ekf2.r, ekf2.eta; PID: kp, ki, kd.
        key: String,
        #[arg(allow_hyphen_values = true)]
        value: f64,
    },
}

/// `--wait` and its tolerances, for `move` and `follow`.
#[derive(Debug, Clone, clap::Args)]
pub struct WaitArgs {
    /// Return only when the motion is done: exit 0 once every joint is
    /// within --tolerance of its target (the move's, or the file's last
    /// row) after the motion's end, printing the final errors; non-zero at
    /// --timeout or when a joint leaves its path by more than
    /// --path-tolerance, naming it.
    #[arg(long)]
    pub wait: bool,
    /// With --wait: how close to its target every joint must come, rad (or m).
    #[arg(long, default_value_t = 0.01, requires = "wait")]
    pub tolerance: f64,
    /// With --wait: give up this long after the command was sent, s
    /// (default: the motion's own duration + 5 s).
    #[arg(long, requires = "wait")]
    pub timeout: Option<f64>,
    /// With --wait: the largest |position - reference| a joint may have
    /// during the motion, rad (or m); past it the reference is brought to
    /// rest (`ctl hold`) and ctl exits non-zero (default: no path tolerance).
    #[arg(long, requires = "wait")]
    pub path_tolerance: Option<f64>,
}

pub fn ctl(args: &CtlArgs) -> anyhow::Result<()> {
    if !ipc_types::names::valid_mesh_name(&args.mesh) || !ipc_types::mesh::config_path(&args.mesh).exists() {
        bail!("no mesh named {:?} is running on this machine (`neuromesh run` prints the name at start)", args.mesh);
    }
    let mesh = Mesh::join(&args.mesh, &format!("ctl-{}", std::process::id()))?;
    let service = mesh.control_open().with_context(|| format!("mesh {:?} has no launcher answering", args.mesh))?;
    let client = service.client_builder().create().context("ctl: client")?;
    // The launcher looks at its requests when woken: on plant/tick, which
    // the gateway notifies only every 16 ticks (ipc_types::mesh::Mesh::plant_tick).
    let nudge = mesh.plant_tick()?.notifier_builder().create().context("ctl: plant/tick")?;
    if let CtlCommand::Stream { source } = &args.command {
        // The robot's joint count, from the launcher (every answer has it).
        let pending = client.send_copy(CtlRequest::new(ctl_command::STATUS, 0)).context("ctl: send")?;
        let _ = nudge.notify();
        let every = nm_runtime::sleep_for(Duration::from_millis(5));
        let status = nm_runtime::wait_for(Duration::from_secs(3), every, || {
            Ok(pending.receive().context("ctl: receive")?.map(|r| *r.payload()))
        })
        .map_err(|_| anyhow::anyhow!("mesh {:?}: the launcher did not answer within 3 s", args.mesh))?;
        return crate::mesh::stream::stream(&mesh, &args.mesh, source, status.motion.joints as usize);
    }
    let request = request(&args.command)?;
    // A motion command goes on to the reference generator, a gain to a controller, and back.
    let forwarded = matches!(
        args.command,
        CtlCommand::Move { .. } | CtlCommand::Follow { .. } | CtlCommand::Hold { .. } | CtlCommand::Set { .. }
    );
    // One request, its answer (`wait` at most): the command's, and --wait's polls.
    let mut ask = |r: CtlRequest, wait: Duration| -> anyhow::Result<CtlResponse> {
        let pending = client.send_copy(r).context("ctl: send")?;
        let _ = nudge.notify();
        let every = nm_runtime::sleep_for(Duration::from_millis(5));
        nm_runtime::wait_for(wait, every, || Ok(pending.receive().context("ctl: receive")?.map(|r| *r.payload())))
            .map_err(|e| match e {
                nm_runtime::WaitEnd::Failed(e) => e,
                _ => anyhow::anyhow!("mesh {:?}: the launcher did not answer within {} s", args.mesh, wait.as_secs()),
            })
    };
    let resp = ask(request, Duration::from_secs(if forwarded { 10 } else { 3 }))?;
    if !forwarded {
        print_status(&resp);
    }
    let message = get_str(&resp.message);
    if resp.ok == 0 {
        bail!("{message}");
    }
    if !message.is_empty() {
        println!("{message}");
    }
    // The target and the motion's own duration, for --wait.
    let waited = match &args.command {
        CtlCommand::Move { to, duration, wait } if wait.wait => Some((to.clone(), *duration, wait)),
        CtlCommand::Follow { file, blend, wait } if wait.wait => {
            let (to, length) = last_row(file, resp.motion.joints as usize)?;
            Some((to, blend + length, wait))
        }
        _ => None,
    };
    if let Some((to, duration, w)) = waited {
        let goal = Goal { to: &to, tolerance: w.tolerance, path_tolerance: w.path_tolerance };
        let timeout = w.timeout.unwrap_or(duration + 5.0);
        return wait_for_goal(&mut ask, &resp.motion, &goal, timeout);
    }
    Ok(())
}

/// A waypoint file's last row (the target of `follow --wait`) and its
/// time after the first row, s.
fn last_row(file: &std::path::Path, joints: usize) -> anyhow::Result<(Vec<f64>, f64)> {
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let (rows, _) = nm_config::parse_csv(&text, joints)
        .map_err(|(line, why)| anyhow::anyhow!("{}: line {line}: {why}", file.display()))?;
    let (first, last) = match (rows.first(), rows.last()) {
        (Some(f), Some(l)) => (f, l),
        _ => bail!("{}: no rows", file.display()),
    };
    Ok((last.q.clone(), last.t - first.t))
}

/// What `ctl move --wait` holds the move to.
struct Goal<'a> {
    to: &'a [f64],
    tolerance: f64,
    path_tolerance: Option<f64>,
}

/// Polls the launcher (its answer carries the move's progress) until every
/// joint is within the goal tolerance after the move's end (Ok, printing the
/// final errors), or a joint leaves its path (the reference is then brought
/// to rest), the move is superseded, the mesh ends or `timeout` (s) passes.
fn wait_for_goal(
    ask: &mut dyn FnMut(CtlRequest, Duration) -> anyhow::Result<CtlResponse>,
    ours: &ipc_types::MotionProgress,
    goal: &Goal,
    timeout: f64,
) -> anyhow::Result<()> {
    if !(goal.tolerance > 0.0 && goal.tolerance.is_finite()) {
        bail!("--tolerance must be a positive distance, not {}", goal.tolerance);
    }
    if let Some(p) = goal.path_tolerance.filter(|p| !(*p > 0.0 && p.is_finite())) {
        bail!("--path-tolerance must be a positive distance, not {p}");
    }
    let started = std::time::Instant::now();
    loop {
        let r = ask(CtlRequest::new(ctl_command::STATUS, 0), Duration::from_secs(3))
            .context("the mesh ended before the motion was done")?;
        let m = &r.motion;
        if (m.start_tick, m.end_tick) != (ours.start_tick, ours.end_tick) {
            bail!(
                "the move was replaced by another motion command (starting at tick {}) before it was done",
                m.start_tick
            );
        }
        let n = goal.to.len().min(m.joints as usize);
        let worst = |v: &mut dyn Iterator<Item = f64>| {
            v.enumerate().fold((0, 0.0f64), |(jw, ew), (j, e)| if e > ew || e.is_nan() { (j, e) } else { (jw, ew) })
        };
        if let Some(p) = goal.path_tolerance {
            let (j, e) = worst(&mut m.path_error[..n].iter().copied());
            if e > p || e.is_nan() {
                let held = ask(CtlRequest::new(ctl_command::HOLD, 0), Duration::from_secs(10));
                let held = match held {
                    Ok(h) if h.ok != 0 => "the reference is brought to rest".to_string(),
                    Ok(h) => format!("bringing the reference to rest was refused: {}", ipc_types::get_str(&h.message)),
                    Err(e) => format!("bringing the reference to rest failed: {e}"),
                };
                bail!("joint {} left its path by {e:.4} (path tolerance {p}) by tick {}: {held}", j + 1, r.tick);
            }
        }
        let errors: Vec<f64> = (0..n).map(|j| m.q[j] - goal.to[j]).collect();
        let (j, e) = worst(&mut errors.iter().map(|e| e.abs()));
        if r.tick >= m.end_tick && e <= goal.tolerance {
            let shown: Vec<String> = errors.iter().map(|e| format!("{e:+.5}")).collect();
            println!(
                "reached at tick {} ({} ticks after the move's end): errors to the target [{}] (tolerance {})",
                r.tick,
                r.tick - m.end_tick,
                shown.join(", "),
                goal.tolerance
            );
            return Ok(());
        }
        if started.elapsed().as_secs_f64() > timeout {
            bail!(
                "timed out after {timeout} s at tick {} (the move ends at tick {}): joint {} is {e:.4} from its target \
                 (tolerance {})",
                r.tick,
                m.end_tick,
                j + 1,
                goal.tolerance
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The request a command line asks for; a bad argument is refused here,
/// before anything is sent.
fn request(c: &CtlCommand) -> anyhow::Result<CtlRequest> {
    let mut r = match *c {
        CtlCommand::Status => CtlRequest::new(ctl_command::STATUS, 0),
        CtlCommand::Kill { joint } => CtlRequest::new(ctl_command::KILL, joint),
        CtlCommand::Restart { joint } => CtlRequest::new(ctl_command::RESTART, joint),
        CtlCommand::Stop => CtlRequest::new(ctl_command::STOP, 0),
        CtlCommand::Move { .. } => CtlRequest::new(ctl_command::MOVE, 0),
        CtlCommand::Follow { .. } => CtlRequest::new(ctl_command::FOLLOW, 0),
        CtlCommand::Hold { .. } => CtlRequest::new(ctl_command::HOLD, 0),
        CtlCommand::Set { joint, .. } => CtlRequest::new(ctl_command::SET, joint),
        CtlCommand::Stream { .. } => bail!("stream is not a request to the launcher"),
    };
    let positive = |d: f64| {
        if d > 0.0 && d.is_finite() {
            Ok(d)
        } else {
            bail!("the duration must be a positive number of seconds, not {d}")
        }
    };
    match c {
        CtlCommand::Move { to, duration, .. } => {
            if to.len() > MAX_JOINTS || to.iter().any(|q| !q.is_finite()) {
                bail!("--to: at most {MAX_JOINTS} finite positions, got {to:?}");
            }
            r.motion.to[..to.len()].copy_from_slice(to);
            r.motion.count = to.len() as u32;
            r.motion.duration = positive(*duration)?;
        }
        CtlCommand::Hold { duration: Some(d) } => r.motion.duration = positive(*d)?,
        CtlCommand::Follow { file, blend, .. } => {
            r.motion.duration = positive(*blend).context("--blend")?;
            // The reference generator reads it: give it the whole path.
            let path = std::fs::canonicalize(file).with_context(|| format!("cannot read {}", file.display()))?;
            let text = path.to_str().with_context(|| format!("{}: not a UTF-8 path", path.display()))?;
            if text.len() >= MOTION_PATH_LEN {
                bail!("{text}: the path is longer than {} bytes; move the file", MOTION_PATH_LEN - 1);
            }
            r.motion.path = ipc_types::put_str(text);
        }
        CtlCommand::Set { key, value, .. } => {
            // The launcher checks the key against the joint's scheme, and the value.
            if key.len() >= TUNE_KEY_LEN {
                bail!("{key:?} is not a gain (keys are at most {} bytes)", TUNE_KEY_LEN - 1);
            }
            r.tune = TuneRequest::new(key, *value);
        }
        _ => {}
    }
    Ok(r)
}

fn print_status(r: &CtlResponse) {
    println!("tick {}", r.tick);
    println!("{:<13} {:<9} {:>8} {:>8} {:>14}  last fault", "process", "state", "pid", "restarts", "fallback ticks");
    for p in &r.processes[..r.count as usize] {
        let state = match p.state {
            process_state::STARTING => "starting",
            process_state::RUNNING => "running",
            process_state::BACKOFF => "back-off",
            _ => "stopped",
        };
        let pid = if p.pid == 0 { "-".to_string() } else { p.pid.to_string() };
        let fb = if p.joint == 0 { "-".to_string() } else { p.fallback_ticks.to_string() };
        println!(
            "{:<13} {:<9} {:>8} {:>8} {:>14}  {}",
            get_str(&p.name),
            state,
            pid,
            p.restarts,
            fb,
            get_str(&p.last_fault)
        );
    }
    for p in &r.processes[..r.count as usize] {
        let note = match p.gains_state {
            gains_state::LAUNCH_FILE => continue,
            gains_state::IN_FORCE => "",
            _ => " (the controller is starting; not yet in force)",
        };
        println!("gains of {} set by ctl: {}{note}", get_str(&p.name), get_str(&p.gains));
    }
}
