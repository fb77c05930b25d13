//! Starting, watching and stopping the mesh's processes.

use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;

/// One started process of the mesh.
pub struct MeshChild {
    /// "gateway", "reference", "joint 1", …
    pub name: String,
    pub child: Child,
    pub exited: Option<ExitStatus>,
}

/// Start `neuromesh <kind> --mesh M --launch L [extra…]` as a child in its own
/// process group (a terminal's Ctrl-C reaches only the launcher, which stops
/// the mesh in order) that receives SIGTERM if the launcher dies.
pub fn spawn(name: &str, kind: &str, mesh: &str, launch: &Path, extra: &[String]) -> anyhow::Result<MeshChild> {
    let exe = std::env::current_exe().context("cannot find the neuromesh executable")?;
    let mut cmd = Command::new(exe);
    cmd.arg(kind).arg("--mesh").arg(mesh).arg("--launch").arg(launch).args(extra);
    start(name, cmd)
}

/// Start another program the same way (own process group, SIGTERM if the
/// launcher dies, stdin closed), in `dir` if given.
pub fn spawn_program(name: &str, program: &Path, args: &[String], dir: Option<&Path>) -> anyhow::Result<MeshChild> {
    let mut cmd = Command::new(program);
    cmd.args(args);
    if let Some(d) = dir {
        cmd.current_dir(d);
    }
    start(name, cmd)
}

fn start(name: &str, mut cmd: Command) -> anyhow::Result<MeshChild> {
    cmd.stdin(Stdio::null());
    nm_runtime::in_own_group_with_pdeathsig(&mut cmd);
    let child = cmd.spawn().with_context(|| format!("cannot start the {name} process"))?;
    Ok(MeshChild { name: name.to_string(), child, exited: None })
}

impl MeshChild {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whether it has exited (status kept once seen).
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.exited.is_none() {
            self.exited = self.child.try_wait().ok().flatten();
        }
        self.exited
    }

    /// Send a signal to the process (if it has not been reaped yet).
    pub fn signal(&self, sig: libc::c_int) {
        // The only failure for our own child's pid: it has exited already.
        let _ = nm_runtime::send_signal(self.child.id(), sig);
    }
}

/// Stop every child still running: SIGTERM, then SIGKILL after `grace`.
pub fn stop_all(mut children: Vec<&mut MeshChild>, grace: Duration) {
    for c in children.iter_mut() {
        if c.poll().is_none() {
            c.signal(libc::SIGTERM);
        }
    }
    let until = Instant::now() + grace;
    while Instant::now() < until && children.iter_mut().any(|c| c.poll().is_none()) {
        std::thread::sleep(Duration::from_millis(10));
    }
    for c in children.iter_mut() {
        if c.poll().is_none() {
            eprintln!("neuromesh: {} (pid {}) ignored SIGTERM, killing it", c.name, c.pid());
            c.signal(libc::SIGKILL);
            let _ = c.child.wait();
            c.exited = c.child.try_wait().ok().flatten();
        }
    }
}

/// A readable exit status: "exit code 1", "killed by signal 9".
pub fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => status.to_string(),
    }
}
