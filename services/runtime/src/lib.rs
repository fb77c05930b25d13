//! Process plumbing shared by every neuromesh service: the common command-line
//! arguments, loading the launch file, signals, the monotonic clock, process names.
//!
//! Not a pure library (it touches signals, files and the clock): services use
//! it, pure libraries never do. It is the OS layer: the workspace's `unsafe`
//! calls are here, behind safe functions, each with its SAFETY note (the one
//! exception: `ipc_types::mesh::listener_fd`, iceoryx2's descriptor accessor,
//! which only ipc-types can call; tests aside). The other crates forbid
//! unsafe code, ipc-types denies it but there.

mod process;
mod pty;
mod serial;

pub use process::{
    context_switches, in_own_group_with_pdeathsig, send_signal, set_normal_scheduling, unlock_memory, SchedState,
    UsageOf,
};
pub use pty::{open_raw_pty, RawPty};
pub use serial::{low_latency, set_low_latency};

mod futex;
mod histogram;
mod startup;
pub use futex::TickSignal;
pub use histogram::Histogram;
pub use startup::{sleep_for, wait_for, WaitEnd};

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use nm_config::Launch;

/// Arguments every mesh process takes from the launcher.
#[derive(Debug, Clone, clap::Args)]
pub struct MeshArgs {
    /// Mesh name printed by `neuromesh run` (selects the iceoryx2 prefix).
    #[arg(long)]
    pub mesh: String,
    /// The resolved launch file the launcher wrote into the run directory.
    #[arg(long)]
    pub launch: PathBuf,
}

impl MeshArgs {
    /// Read and check the launch file; errors name the file.
    pub fn load(&self) -> anyhow::Result<Launch> {
        load_launch(&self.launch)
    }
}

/// Read and check a launch file and the robot file it names (relative to the
/// launch file's folder); errors name the file and, where it applies, the
/// joint, link and key.
pub fn load_launch(path: &std::path::Path) -> anyhow::Result<Launch> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read launch file {}", path.display()))?;
    let dir = path.parent().unwrap_or(std::path::Path::new(".")).to_path_buf();
    let load_robot = |rel: &str| -> Result<(String, String), nm_config::RobotReadError> {
        let p = dir.join(rel);
        let shown = p.display().to_string();
        std::fs::read_to_string(&p)
            .map(|t| (t, shown.clone()))
            .map_err(|error| nm_config::RobotReadError { file: shown, error })
    };
    Ok(Launch::parse(&text, &path.display().to_string(), &load_robot)?)
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Install SIGINT/SIGTERM handlers that set the stop flag (no SA_RESTART, so a
/// blocking wait returns early). iceoryx2's own handling is disabled in
/// `ipc_types::Mesh::join`. A handler that cannot be installed is reported on
/// stderr, naming the signal and the call; the process goes on (that signal
/// then ends it at once, without a clean stop, which the launcher sees as an exit).
pub fn install_stop_handler() {
    for (sig, name) in [(libc::SIGINT, "SIGINT"), (libc::SIGTERM, "SIGTERM")] {
        if let Err(e) = set_stop_handler(sig) {
            eprintln!(
                "{}: warning: sigaction({name}) failed ({e}); {name} ends this process without a clean stop",
                process_label()
            );
        }
    }
}

fn set_stop_handler(sig: libc::c_int) -> std::io::Result<()> {
    // SAFETY: sigaction is plain data (all-zero is valid: no flags, so no
    // SA_RESTART); the handler only stores to an atomic, which is
    // async-signal-safe; both calls write only into the struct we own.
    let rc = unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(sig, &sa, std::ptr::null_mut())
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The executable's name and the pid, for a warning printed before the process has named itself.
fn process_label() -> String {
    let exe = std::env::args().next().unwrap_or_default();
    let exe = std::path::Path::new(&exe).file_name().map_or("neuromesh".into(), |f| f.to_string_lossy().into_owned());
    format!("{exe} (pid {})", std::process::id())
}

/// Whether SIGINT or SIGTERM has arrived.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Name the process (what `ps -o comm` and `top` show), e.g. "nm-joint-1",
/// and ask the kernel to send SIGTERM if the launcher dies, so no mesh process
/// outlives its launcher. Either `prctl` failing is reported on stderr, naming
/// the call and what it means; the process goes on (the name is cosmetic; a
/// process without the death signal is still stopped by the launcher's SIGTERM
/// when the launcher ends in order).
pub fn set_process_identity(name: &str) {
    let mut buf = [0u8; 16];
    let n = name.len().min(15);
    buf[..n].copy_from_slice(&name.as_bytes()[..n]);
    // SAFETY: PR_SET_NAME reads a NUL-terminated buffer of at most 16 bytes:
    // ours has 16, the last always NUL.
    if unsafe { libc::prctl(libc::PR_SET_NAME, buf.as_ptr() as libc::c_ulong, 0, 0, 0) } != 0 {
        eprintln!(
            "{name}: warning: prctl(PR_SET_NAME) failed ({}); ps shows another name",
            std::io::Error::last_os_error()
        );
    }
    // SAFETY: PR_SET_PDEATHSIG takes a signal number only.
    if unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) } != 0 {
        let e = std::io::Error::last_os_error();
        eprintln!("{name}: warning: prctl(PR_SET_PDEATHSIG) failed ({e}); this process may outlive its launcher if the launcher is killed");
    }
}

/// Run the calling process under SCHED_FIFO at `priority` (1–99), so an
/// ordinary process starting on the same cores (a restarted controller, a
/// build) cannot delay the control loop. Err with the reason where it is not
/// permitted (no CAP_SYS_NICE / RLIMIT_RTPRIO); the caller decides.
pub fn set_realtime_priority(priority: i32) -> Result<(), String> {
    process::set_scheduler(libc::SCHED_FIFO, priority)
}

/// Pin the calling process to `cpus` (empty: leave it alone). Err names the
/// CPUs and the reason (e.g. a CPU this machine does not have).
pub fn set_affinity(cpus: &[usize]) -> Result<(), String> {
    if cpus.is_empty() {
        return Ok(());
    }
    // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checks against its size
    // (the launch file's CPUs are validated < 1024 = CPU_SETSIZE).
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!("cannot pin to CPUs {cpus:?}: {}", std::io::Error::last_os_error()))
    }
}

/// The CPUs the calling thread may run on, ascending.
pub fn allowed_cpus() -> Result<Vec<usize>, String> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes at most its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(format!("cannot read this process's CPUs: {}", std::io::Error::last_os_error()));
        }
        Ok((0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect())
    }
}

/// Turn `run.placement` into CPUs: where `run.affinity` is empty, it becomes
/// the placement's control CPUs among the ones this process may use (the
/// launcher and the bench call this before writing the launch file the mesh
/// processes read, so they all pin to the same CPUs).
pub fn resolve_placement(launch: &mut Launch) -> Result<(), String> {
    if launch.run.affinity.is_empty() {
        launch.run.affinity = launch.run.placement.control_cpus(&allowed_cpus()?);
    }
    Ok(())
}

/// Of the CPUs `allowed`, those that are not the control CPUs `cpus`.
fn apart_from(allowed: Vec<usize>, cpus: &[usize]) -> Vec<usize> {
    allowed.into_iter().filter(|c| !cpus.contains(c)).collect()
}

/// The launcher's own placement under `run.affinity = cpus`: the CPUs this
/// process may use that are not the control loop's, so the launcher (the
/// recorder), the reference generator and the logger, which inherit it, stay
/// off the control CPUs; the control processes pin themselves to `cpus` once
/// set up ([`apply_run_knobs`]). Where no CPU is left outside (or `cpus` is
/// empty) this is [`set_affinity`]`(cpus)`. Returns the CPUs taken.
pub fn set_affinity_beside(cpus: &[usize]) -> Result<Vec<usize>, String> {
    if cpus.is_empty() {
        return Ok(Vec::new());
    }
    let allowed = allowed_cpus()?;
    // Pinning to `cpus` first checks them (a CPU the machine lacks is refused).
    set_affinity(cpus)?;
    let beside = apart_from(allowed, cpus);
    if beside.is_empty() {
        return Ok(cpus.to_vec());
    }
    set_affinity(&beside)?;
    Ok(beside)
}

/// Once a control-loop process is set up, apply the launch file's run knobs:
/// the CPU affinity, mlockall, and in realtime mode SCHED_FIFO at
/// `run.rt_priority` (0: leave it alone). Warns, once, for each knob that is
/// not permitted and goes on without it. Returns what [`ControlKnobs::leave`]
/// needs to leave the control CPUs.
///
/// Not in lockstep: there a mesh keeps its CPU busy, and the kernel's
/// real-time throttling (95 % of each second by default) then stops it for
/// 50 ms a second, which cost more than the real-time class gained (the
/// round trip 83 against 89 µs, the throughput no better; docs/performance.md).
pub fn apply_run_knobs(launch: &Launch, who: &str) -> ControlKnobs {
    let cpus = &launch.run.affinity;
    let beside = if cpus.is_empty() { Vec::new() } else { apart_from(allowed_cpus().unwrap_or_default(), cpus) };
    if let Err(e) = set_affinity(cpus) {
        eprintln!("{who}: {e}; running unpinned");
    }
    apply_knobs_beside(launch, who);
    ControlKnobs { beside }
}

/// [`apply_run_knobs`] but for the CPUs: a process that serves the control
/// loop without taking its CPUs' time (the virtual ANAT device, the bridge)
/// keeps the ones it was started on, beside the control CPUs; SCHED_FIFO in
/// realtime mode only.
pub fn apply_knobs_beside(launch: &Launch, who: &str) {
    if launch.run.mlockall {
        // SAFETY: plain syscall; locks this process's current and future pages.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            eprintln!("{who}: mlockall failed ({}); memory stays pageable", std::io::Error::last_os_error());
        }
    }
    if launch.run.clock != nm_config::ClockMode::Realtime || launch.run.rt_priority == 0 {
        return;
    }
    if let Err(e) = set_realtime_priority(launch.run.rt_priority as i32) {
        eprintln!("{who}: cannot run at SCHED_FIFO priority {} ({e}); running at normal priority, deadlines may be missed under load", launch.run.rt_priority);
    }
}

/// What a control-loop process needs to leave the control loop's CPUs
/// ([`apply_run_knobs`]'s result).
#[derive(Debug, Clone, Default)]
pub struct ControlKnobs {
    /// The CPUs it was started on that are not the control CPUs (empty:
    /// unpinned, or no CPU apart).
    beside: Vec<usize>,
}

impl ControlKnobs {
    /// Leave the control loop: normal scheduling (SCHED_OTHER), and the CPUs
    /// beside the control CPUs — e.g. once a controller has answered the last
    /// tick or is told to stop. Its teardown (unmapping, exit) must not hold
    /// up the processes still in the loop on a shared CPU: a kernel built
    /// without full preemption (this machine's) does not preempt a process
    /// inside that work even for a SCHED_FIFO one, and a teardown cost the
    /// others ~3 ms each (docs/performance.md). Best effort.
    pub fn leave(&self) {
        let _ = process::set_scheduler(libc::SCHED_OTHER, 0);
        let _ = set_affinity(&self.beside);
    }
}

/// Bytes an unprivileged process may still write on the file system holding
/// `path` (statvfs: available blocks × fragment size).
pub fn available_bytes(path: &std::path::Path) -> std::io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    // SAFETY: all-zero is a valid statvfs (plain integers).
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: a NUL-terminated path and a statvfs we own, for the call.
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(st.f_bavail as u64 * st.f_frsize as u64)
}

/// CLOCK_MONOTONIC in nanoseconds.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleep until CLOCK_MONOTONIC reaches `deadline_ns` (absolute: no drift from
/// repeated relative sleeps). Returns early on a signal.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: plain syscall with a valid timespec.
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
}

/// Sleep until `fd` is readable or CLOCK_MONOTONIC passes `deadline_ns`,
/// with high-resolution timers (`ppoll`). iceoryx2's own listener timeout is a
/// socket receive timeout, which the kernel rounds to whole jiffies (4–10 ms):
/// far too coarse for a 1–2 ms command deadline. Returns true if readable.
pub fn wait_readable_until(fd: std::os::fd::RawFd, deadline_ns: u64) -> bool {
    let left = deadline_ns.saturating_sub(monotonic_ns());
    let ts = libc::timespec {
        tv_sec: (left / 1_000_000_000) as libc::time_t,
        tv_nsec: (left % 1_000_000_000) as libc::c_long,
    };
    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    let n = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    n > 0 && pfd.revents & libc::POLLIN != 0
}

/// Sleep until `fd` is ready or `timeout` has passed (`poll(2)`, millisecond
/// resolution): Ok(true) if a read would not block — data, or a hang-up or
/// an error that the read then reports — Ok(false) on timeout. A signal
/// (EINTR) is an Err of kind Interrupted, for the caller to check its stop flag.
pub fn wait_readable(fd: std::os::fd::BorrowedFd<'_>, timeout: std::time::Duration) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    let mut pfd = libc::pollfd { fd: fd.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    let ms = timeout.as_millis().min(i32::MAX as u128) as libc::c_int;
    // SAFETY: one valid pollfd that we own, on a descriptor borrowed open for the call.
    match unsafe { libc::poll(&mut pfd, 1, ms) } {
        0 => Ok(false),
        n if n > 0 => Ok(true),
        _ => Err(std::io::Error::last_os_error()),
    }
}

/// A Duration from nanoseconds, saturating at zero.
pub fn until(deadline_ns: u64, now_ns: u64) -> std::time::Duration {
    std::time::Duration::from_nanos(deadline_ns.saturating_sub(now_ns))
}

/// A process's exit: success, or the error with its causes on standard error
/// as "`who`: error: …" (every executable of the mesh ends this way).
pub fn exit_code(who: &str, result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{who}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// `madvise` advice of Linux 5.14: map every page of the range now, as a
/// read (write) would (not in the libc crate).
const MADV_POPULATE_READ: libc::c_int = 22;
const MADV_POPULATE_WRITE: libc::c_int = 23;

/// A writable mapping larger than this is left to fault as it is used (a
/// thread's stack, the plant state's 50 MB segment): populating it would
/// take its memory whether or not it is ever touched.
const PREFAULT_WRITABLE_MAX: usize = 1 << 20;

/// Map this process's pages now instead of a page fault at their first use:
/// its code and read-only data (the program and its libraries, any size:
/// the page cache's pages, shared, no memory of its own) and its writable
/// mappings of up to 1 MiB (heap, stack, iceoryx2's segments and
/// connections). A control-loop process calls it just before it announces
/// itself: its first tick ran code and touched data that set-up had not, and
/// those faults made tick 0 take up to 1.4 ms, a miss in a third of realtime runs
/// (and often tick 1 as well). Nothing is locked (`run.mlockall` does that).
/// Returns the bytes mapped; a kernel without the advice (before 5.14)
/// maps nothing, and the process faults as before.
pub fn prefault() -> usize {
    let Ok(maps) = std::fs::read_to_string("/proc/self/maps") else { return 0 };
    let mut mapped = 0;
    for line in maps.lines() {
        // address perms offset dev inode [path]
        let mut f = line.split_whitespace();
        let (Some(range), Some(perms)) = (f.next(), f.next()) else { continue };
        let path = f.nth(3).unwrap_or("");
        let Some((a, b)) = range.split_once('-') else { continue };
        let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16)) else { continue };
        let p = perms.as_bytes();
        let advice = match (p.first(), p.get(1)) {
            (Some(b'r'), Some(b'w')) if b - a <= PREFAULT_WRITABLE_MAX => MADV_POPULATE_WRITE,
            (Some(b'r'), Some(b'-'))
                if path.starts_with('/') && (p.get(3) == Some(&b'p') || b - a <= PREFAULT_WRITABLE_MAX) =>
            {
                MADV_POPULATE_READ
            }
            _ => continue,
        };
        // SAFETY: advice on a mapping of our own; it changes no contents.
        if unsafe { libc::madvise(a as *mut libc::c_void, b - a, advice) } == 0 {
            mapped += b - a;
        }
    }
    mapped
}

#[cfg(test)]
mod placement_tests {
    /// The calling thread's CPUs (affinity is per thread).
    fn cpus() -> Vec<usize> {
        // SAFETY: plain data out of the call.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            assert_eq!(libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set), 0);
            (0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
        }
    }

    #[test]
    fn the_launcher_goes_beside_the_control_cpus_and_on_them_only_when_none_is_left() {
        std::thread::spawn(|| {
            let before = cpus();
            let control = [before[0]];
            let took = super::set_affinity_beside(&control).unwrap();
            let expected: Vec<usize> = before.iter().copied().filter(|&c| c != before[0]).collect();
            if expected.is_empty() {
                assert_eq!(took, control, "a one-CPU machine: everything on the control CPU");
            } else {
                assert_eq!(took, expected);
            }
            assert_eq!(cpus(), took, "the thread now runs where it said");
            // Nothing left beside: on the control CPUs.
            assert_eq!(super::set_affinity_beside(&took).unwrap(), took);
            assert!(super::set_affinity_beside(&[1023]).is_err(), "a CPU the machine lacks is refused");
            assert_eq!(super::set_affinity_beside(&[]).unwrap(), Vec::<usize>::new());
        })
        .join()
        .unwrap();
    }
}

#[cfg(test)]
mod prefault_tests {
    /// Pages of `len` bytes at `at` that are in memory (mincore).
    fn resident(at: *mut libc::c_void, len: usize) -> usize {
        let mut v = vec![0u8; len / 4096];
        // SAFETY: a mapping of this test's own; the vector has a byte per page.
        assert_eq!(unsafe { libc::mincore(at, len, v.as_mut_ptr()) }, 0);
        v.iter().filter(|&&b| b & 1 != 0).count()
    }

    /// A fresh anonymous mapping (`flags`: shared or private), unmapped by the test.
    fn anonymous(len: usize, flags: libc::c_int) -> *mut libc::c_void {
        // SAFETY: a new mapping of the test's own.
        let m = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                flags | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        assert_ne!(m, libc::MAP_FAILED);
        m
    }

    #[test]
    fn prefault_maps_small_writable_mappings_and_leaves_large_ones_to_fault() {
        let (small, large) = (256 << 10, 4 << 20);
        // The small one shared, so the kernel cannot merge it with a private
        // neighbour into one mapping over the limit.
        let (s, l) = (anonymous(small, libc::MAP_SHARED), anonymous(large, libc::MAP_PRIVATE));
        assert_eq!((resident(s, small), resident(l, large)), (0, 0), "fresh mappings are not in memory yet");
        let mapped = super::prefault();
        assert!(mapped >= small, "mapped {mapped} bytes");
        assert_eq!(resident(s, small), small / 4096, "every page of the 256 KiB mapping is in");
        assert_eq!(resident(l, large), 0, "the 4 MiB mapping is left alone");
        // SAFETY: the test's own mappings.
        unsafe {
            libc::munmap(s, small);
            libc::munmap(l, large);
        }
    }
}
