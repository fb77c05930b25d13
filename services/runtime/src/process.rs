//! Processes: starting children in their own group, signalling them, this
//! process's scheduling state and context switches — the safe face of
//! `setpgid`, `prctl`, `kill`, `getrusage` and the `sched_*` calls for the
//! launcher and the benchmark.

use std::io;
use std::os::unix::process::CommandExt;
use std::process::Command;

/// Makes `cmd`'s child the leader of a process group of its own (a terminal's
/// Ctrl-C then reaches only the launcher, which stops the mesh in order) and
/// asks the kernel to send it SIGTERM when the thread that started it exits
/// (`PR_SET_PDEATHSIG`: no mesh process outlives its launcher). If either call
/// fails in the child, `cmd.spawn()` fails with that error and nothing runs.
pub fn in_own_group_with_pdeathsig(cmd: &mut Command) -> &mut Command {
    // SAFETY: between fork and exec the closure makes only async-signal-safe
    // calls (setpgid, prctl, reading errno) and allocates nothing.
    unsafe {
        cmd.pre_exec(|| {
            if libc::setpgid(0, 0) != 0 {
                return Err(io::Error::last_os_error());
            }
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(io::Error::last_os_error());
            }
            Ok(())
        })
    }
}

/// Sends `signal` (e.g. `libc::SIGTERM`; 0 only checks that the process
/// exists) to the one process `pid`. Err with the OS reason (ESRCH: no such
/// process), or InvalidInput for a pid that `kill(2)` would take as a process
/// group (0, or above `i32::MAX`).
pub fn send_signal(pid: u32, signal: i32) -> io::Result<()> {
    let pid = match libc::pid_t::try_from(pid) {
        Ok(p) if p > 0 => p,
        _ => return Err(io::Error::new(io::ErrorKind::InvalidInput, format!("kill: {pid} is not one process id"))),
    };
    // SAFETY: kill takes plain integers; a positive pid names one process.
    if unsafe { libc::kill(pid, signal) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// The last OS error, its message naming the call.
fn os_err(what: &str) -> io::Error {
    let e = io::Error::last_os_error();
    io::Error::new(e.kind(), format!("{what}: {e}"))
}

/// Whose resource usage [`context_switches`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UsageOf {
    /// The calling process (`RUSAGE_SELF`).
    This,
    /// Its terminated children that have been waited for, and theirs (`RUSAGE_CHILDREN`).
    Children,
}

/// Context switches so far, `(voluntary, involuntary)` (`getrusage(2)`'s
/// `ru_nvcsw`, `ru_nivcsw`): a voluntary one is a sleep (a wake-up later), an
/// involuntary one a preemption. getrusage cannot fail for these arguments.
pub fn context_switches(of: UsageOf) -> (u64, u64) {
    let who = match of {
        UsageOf::This => libc::RUSAGE_SELF,
        UsageOf::Children => libc::RUSAGE_CHILDREN,
    };
    // SAFETY: rusage is plain data (all-zero is valid); getrusage fills the struct we own.
    let u = unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        libc::getrusage(who, &mut u);
        u
    };
    (u.ru_nvcsw as u64, u.ru_nivcsw as u64)
}

/// The calling process's scheduling policy, priority and CPU affinity, saved
/// to be put back later (a benchmark case that changes them for itself).
#[derive(Clone, Copy)]
pub struct SchedState {
    policy: i32,
    param: libc::sched_param,
    cpus: libc::cpu_set_t,
}

impl std::fmt::Debug for SchedState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SchedState")
            .field("policy", &self.policy)
            .field("priority", &self.param.sched_priority)
            .finish_non_exhaustive()
    }
}

impl SchedState {
    /// Reads the calling process's policy, priority and affinity. Err names the call.
    pub fn save() -> io::Result<Self> {
        // SAFETY: sched_param and cpu_set_t are plain data (all-zero is valid);
        // the queries act on this process and write into structs we own, the
        // affinity call with the set's true size.
        unsafe {
            let mut param: libc::sched_param = std::mem::zeroed();
            if libc::sched_getparam(0, &mut param) != 0 {
                return Err(os_err("sched_getparam"));
            }
            let mut cpus: libc::cpu_set_t = std::mem::zeroed();
            if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut cpus) != 0 {
                return Err(os_err("sched_getaffinity"));
            }
            let policy = libc::sched_getscheduler(0);
            if policy < 0 {
                return Err(os_err("sched_getscheduler"));
            }
            Ok(Self { policy, param, cpus })
        }
    }

    /// Puts the saved policy, priority and affinity back on the calling
    /// process; both are attempted, Err names the first call that failed.
    pub fn restore(&self) -> io::Result<()> {
        // SAFETY: plain syscall on this process with the parameter `save` read.
        let sched = (unsafe { libc::sched_setscheduler(0, self.policy, &self.param) } != 0)
            .then(|| os_err("sched_setscheduler"));
        // SAFETY: as above, with the set's true size.
        let affinity = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &self.cpus) };
        let affinity = (affinity != 0).then(|| os_err("sched_setaffinity"));
        sched.or(affinity).map_or(Ok(()), Err)
    }
}

/// Runs the calling process under the normal time-sharing policy
/// (SCHED_OTHER), whatever its parent ran as. Err with the reason.
pub fn set_normal_scheduling() -> Result<(), String> {
    set_scheduler(libc::SCHED_OTHER, 0)
}

/// `sched_setscheduler` on the calling process. Err with the reason.
pub(crate) fn set_scheduler(policy: libc::c_int, priority: i32) -> Result<(), String> {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: plain syscall on the calling process with a valid parameter.
    if unsafe { libc::sched_setscheduler(0, policy, &param) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error().to_string())
    }
}

/// Unlocks every page of the calling process (`munlockall`: undoes
/// `run.mlockall`). Err with the reason.
pub fn unlock_memory() -> Result<(), String> {
    // SAFETY: plain syscall on the calling process.
    if unsafe { libc::munlockall() } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signals_reach_one_process_never_a_group() {
        assert_eq!(send_signal(0, 0).unwrap_err().kind(), io::ErrorKind::InvalidInput);
        assert_eq!(send_signal(u32::MAX, 0).unwrap_err().kind(), io::ErrorKind::InvalidInput);
        send_signal(std::process::id(), 0).expect("this process exists");
        let mut child = Command::new("sleep").arg("30").spawn().expect("start sleep");
        send_signal(child.id(), libc::SIGKILL).expect("signal the child");
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(child.wait().unwrap().signal(), Some(libc::SIGKILL));
    }

    #[test]
    fn a_child_leads_its_own_group() {
        let mut cmd = Command::new("sh");
        // Field 5 of /proc/PID/stat is the process group (shell builtins only).
        cmd.arg("-c").arg("read -r _pid _comm _state _ppid pgrp _rest < /proc/$$/stat; echo $pgrp $$");
        let out = in_own_group_with_pdeathsig(&mut cmd).output().expect("start sh");
        let text = String::from_utf8_lossy(&out.stdout);
        let words: Vec<&str> = text.split_whitespace().collect();
        assert_eq!(words.len(), 2, "{text:?}");
        assert_eq!(words[0], words[1], "pgid = pid");
    }

    #[test]
    fn sched_state_round_trips_and_switches_are_counted() {
        let s = SchedState::save().expect("save");
        s.restore().expect("restore what was saved");
        let (v0, _) = context_switches(UsageOf::This);
        std::thread::sleep(std::time::Duration::from_millis(2));
        let (v1, _) = context_switches(UsageOf::This);
        assert!(v1 > v0, "a sleep is a voluntary switch: {v0} -> {v1}");
    }
}
