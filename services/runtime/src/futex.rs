//! The per-tick wake-up over futex words in shared memory (issue 12,
//! docs/performance.md): one `FUTEX_WAKE` wakes every controller of a tick,
//! and the last command in wakes the gateway — one system call per side per
//! tick, where iceoryx2 0.10's Unix-datagram event costs about ten.
//!
//! The words carry no payload (states and commands stay on iceoryx2) and are
//! no lock: a process that dies at any moment, even inside a wait or between
//! its command and its count, can only make the gateway wait to its deadline
//! for that tick, never longer (the gateway's waits are bounded by absolute
//! CLOCK_MONOTONIC deadlines).
//!
//! Layout of the file (`/dev/shm/nm_<mesh>_tick_signal`, removed with the
//! mesh's other files): word 0 `tick`, the sequence every controller waits
//! on (bumped once per tick after the states are out); word 1 `answers`, the
//! commands in this tick (reset before the states go out).

use std::fs::{File, OpenOptions};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

const WORDS: usize = 16;
const TICK: usize = 0;
const ANSWERS: usize = 1;

/// A page of shared `AtomicU32` words, mapped from a file (in /dev/shm).
struct SharedWords {
    ptr: NonNull<AtomicU32>,
    _file: File,
}

// SAFETY: the mapping is only ever accessed through `&AtomicU32`, which is
// Sync; the pointer stays valid until Drop unmaps it.
unsafe impl Send for SharedWords {}
// SAFETY: as above: shared access is atomic only.
unsafe impl Sync for SharedWords {}

impl SharedWords {
    fn map(path: &Path, create: bool) -> std::io::Result<Self> {
        let file = OpenOptions::new().read(true).write(true).create(create).truncate(create).open(path)?;
        let len = (WORDS * 4) as u64;
        if create {
            file.set_len(len)?;
        } else if file.metadata()?.len() < len {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, "tick signal file too short"));
        }
        use std::os::fd::AsRawFd;
        // SAFETY: a fresh shared mapping of a file we hold open and that is at
        // least `len` bytes long; the kernel picks the address.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                WORDS * 4,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error());
        }
        let ptr = NonNull::new(p.cast::<AtomicU32>()).ok_or_else(std::io::Error::last_os_error)?;
        Ok(Self { ptr, _file: file })
    }

    fn word(&self, i: usize) -> &AtomicU32 {
        assert!(i < WORDS);
        // SAFETY: in bounds of the mapping, 4-byte aligned (page aligned base),
        // valid for the life of `self`; AtomicU32 has the layout of u32.
        unsafe { &*self.ptr.as_ptr().add(i) }
    }
}

impl Drop for SharedWords {
    fn drop(&mut self) {
        // SAFETY: unmapping exactly what `map` mapped; no reference outlives `self`.
        unsafe { libc::munmap(self.ptr.as_ptr().cast(), WORDS * 4) };
    }
}

fn futex(word: &AtomicU32, op: libc::c_int, val: u32, timeout: *const libc::timespec, bitset: u32) -> libc::c_long {
    // SAFETY: `word` is a valid, aligned u32 for the call; the kernel reads
    // `timeout` only for the wait operations, where it points to a live timespec.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), op, val, timeout, std::ptr::null::<u32>(), bitset) }
}

/// Sleep while `word` holds `expected`, at most `timeout` (relative). Returns
/// at once if it holds another value; early on a signal or a spurious wake-up.
fn wait(word: &AtomicU32, expected: u32, timeout: Duration) {
    let ts =
        libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    futex(word, libc::FUTEX_WAIT, expected, &ts, 0);
}

/// Sleep while `word` holds `expected`, until CLOCK_MONOTONIC reaches
/// `deadline_ns` (absolute, FUTEX_WAIT_BITSET).
fn wait_until(word: &AtomicU32, expected: u32, deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    futex(word, libc::FUTEX_WAIT_BITSET, expected, &ts, libc::FUTEX_BITSET_MATCH_ANY as u32);
}

fn wake(word: &AtomicU32, n: u32) {
    futex(word, libc::FUTEX_WAKE, n, std::ptr::null(), 0);
}

/// A mesh's per-tick wake-up (see the module's text). The gateway creates it,
/// the controllers open it.
pub struct TickSignal {
    words: SharedWords,
}

impl TickSignal {
    /// Create (or reset) the signal at `path`: the gateway, before it announces itself.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self { words: SharedWords::map(path, true)? })
    }

    /// Open the signal the gateway created: a controller (also after a restart).
    pub fn open(path: &Path) -> std::io::Result<Self> {
        Ok(Self { words: SharedWords::map(path, false)? })
    }

    /// The signal at `path` if the launch file's `run.wakeup` selects it
    /// (None: iceoryx2's events): created by the gateway (`create`), opened
    /// by a controller. Err names `who` and the file.
    pub fn for_launch(
        launch: &nm_config::Launch,
        path: &Path,
        create: bool,
        who: &str,
    ) -> anyhow::Result<Option<Self>> {
        if launch.run.wakeup != nm_config::Wakeup::Futex {
            return Ok(None);
        }
        let s = if create { Self::create(path) } else { Self::open(path) };
        let verb = if create { "create" } else { "open" };
        Ok(Some(s.map_err(|e| anyhow::anyhow!("{who}: cannot {verb} {}: {e}", path.display()))?))
    }

    fn tick(&self) -> &AtomicU32 {
        self.words.word(TICK)
    }

    fn answers_word(&self) -> &AtomicU32 {
        self.words.word(ANSWERS)
    }

    /// Gateway, before the states of a tick go out: no answers yet. (A
    /// controller that answers the previous tick after this reset counts into
    /// this tick's answers; [`TickSignal::answered`] copes with that.)
    pub fn reset_answers(&self) {
        self.answers_word().store(0, Ordering::SeqCst);
    }

    /// Gateway, once every state of the tick is published: wake every controller.
    pub fn broadcast(&self) {
        self.tick().fetch_add(1, Ordering::SeqCst);
        wake(self.tick(), i32::MAX as u32);
    }

    /// Commands counted in since the last reset.
    pub fn answers(&self) -> u32 {
        self.answers_word().load(Ordering::SeqCst)
    }

    /// Gateway: sleep while the count is still `seen` (read before the
    /// commands were checked, so none is missed), until `deadline_ns`.
    pub fn wait_answers(&self, seen: u32, deadline_ns: u64) {
        wait_until(self.answers_word(), seen, deadline_ns);
    }

    /// The tick sequence now (controller: read it before looking for a new state).
    pub fn sequence(&self) -> u32 {
        self.tick().load(Ordering::SeqCst)
    }

    /// Controller: sleep while the sequence is still `seen`, at most `timeout`.
    pub fn wait_tick(&self, seen: u32, timeout: Duration) {
        wait(self.tick(), seen, timeout);
    }

    /// Controller, after its command is published: count it in, and if that
    /// makes `joints` (or more: a late answer to the tick before may have
    /// counted too) wake the gateway.
    pub fn answered(&self, joints: u32) {
        if self.answers_word().fetch_add(1, Ordering::SeqCst) + 1 >= joints {
            wake(self.answers_word(), 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(tag: &str) -> std::path::PathBuf {
        std::path::PathBuf::from(format!("/dev/shm/nm_test_{}_{tag}", std::process::id()))
    }

    #[test]
    fn a_broadcast_wakes_a_sleeping_controller_and_the_last_answer_the_gateway() {
        let p = path("wake");
        let gw = TickSignal::create(&p).unwrap();
        let ctl = TickSignal::open(&p).unwrap();
        let seen = ctl.sequence();
        let t = std::thread::spawn(move || {
            ctl.wait_tick(seen, Duration::from_secs(5));
            let woke_at = crate::monotonic_ns();
            let woke = ctl.sequence() != seen;
            ctl.answered(2);
            ctl.answered(2);
            (woke, woke_at)
        });
        std::thread::sleep(Duration::from_millis(50));
        gw.reset_answers();
        // The controller must sleep until the broadcast, not return before it
        // (a clock comparison, not a duration: a late-started thread is fine).
        let sent = crate::monotonic_ns();
        gw.broadcast();
        let deadline = crate::monotonic_ns() + 5_000_000_000;
        while gw.answers() < 2 && crate::monotonic_ns() < deadline {
            gw.wait_answers(gw.answers(), deadline);
        }
        let (woke, woke_at) = t.join().unwrap();
        assert!(
            woke && woke_at >= sent,
            "woken by the broadcast: {woke}, {} ns after it",
            woke_at as i64 - sent as i64
        );
        assert_eq!(gw.answers(), 2);
        std::fs::remove_file(&p).unwrap();
    }

    #[test]
    fn the_gateways_wait_ends_at_its_deadline_when_nobody_answers() {
        let p = path("deadline");
        let gw = TickSignal::create(&p).unwrap();
        let t0 = crate::monotonic_ns();
        gw.wait_answers(0, t0 + 20_000_000);
        let waited = crate::monotonic_ns() - t0;
        // Not before the deadline, and not a whole deadline after it (an
        // over-wait the gateway would turn into a missed period; the timer's
        // own lateness is tens of µs).
        assert!((20_000_000..40_000_000).contains(&waited), "waited {waited} ns for a 20 ms deadline");
        // A stale count returns at once.
        let t1 = crate::monotonic_ns();
        gw.wait_answers(7, t1 + 2_000_000_000);
        assert!(crate::monotonic_ns() - t1 < 1_000_000_000);
        assert!(TickSignal::open(&path("missing")).is_err());
        std::fs::remove_file(&p).unwrap();
    }
}
