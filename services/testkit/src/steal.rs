//! How much of the machine's CPU time the hypervisor took while a timing
//! test ran (`steal` in `/proc/stat`).
//!
//! The serial link's tests measure replies against deadlines of a
//! millisecond or two. On the shared 2-vCPU VMs these tests run on, the
//! hypervisor now and then stops a vCPU for 10–30 ms, and their failures
//! follow its steal: ten runs of nm-plant-anat's start-up tests here failed
//! 1–4 of 7 tests with 91–348 ticks of steal over the run (11–40 % of the
//! CPUs' time), none with 27 or 56 (3–7 %) (docs/testing.md, "Timing
//! tests"). A 1 kHz probe thread to see the stalls themselves made the
//! steal, and the failures, worse; the counter costs nothing.
//!
//! A timing test reads a [`Steal`] over its run and holds the code to its
//! strict bound when the machine was quiet ([`Steal::quiet`]); on a noisy
//! machine to a bound that still fails on what the test is for (a wrong
//! echo or timeout makes nearly every period bad), and says so.

/// The steal fraction below which a machine counts as quiet: the runs that
/// passed here had up to 7 %; those that failed, 11 % and more.
pub const QUIET: f64 = 0.05;

/// Steal and total CPU time (all CPUs, `/proc/stat`'s first line) at the start.
pub struct Steal {
    start: Option<(u64, u64)>,
}

impl Steal {
    /// Starts counting (nothing to count where `/proc/stat` has no steal:
    /// then the machine counts as quiet).
    pub fn start() -> Self {
        Self { start: read() }
    }

    /// The share of all CPUs' time the hypervisor took since [`Steal::start`], 0–1.
    pub fn fraction(&self) -> f64 {
        match (self.start, read()) {
            (Some((s0, t0)), Some((s1, t1))) if t1 > t0 => (s1 - s0) as f64 / (t1 - t0) as f64,
            _ => 0.0,
        }
    }

    /// Whether the hypervisor took less than [`QUIET`] of the CPUs' time.
    pub fn quiet(&self) -> bool {
        self.fraction() < QUIET
    }

    /// "the hypervisor took 12 % of the CPUs' time (noisy: above 5 %)", for a message.
    pub fn summary(&self) -> String {
        let f = self.fraction();
        let kind = if f < QUIET { "quiet" } else { "noisy" };
        format!("the hypervisor took {:.1} % of the CPUs' time ({kind}: {:.0} % is the line)", f * 100.0, QUIET * 100.0)
    }
}

/// (steal, total) in the kernel's ticks, from `/proc/stat`'s `cpu` line.
fn read() -> Option<(u64, u64)> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    parse(text.lines().next()?)
}

/// `cpu  user nice system idle iowait irq softirq steal guest guest_nice`:
/// steal is the eighth figure; guest time is counted in user's already.
fn parse(line: &str) -> Option<(u64, u64)> {
    let mut fields = line.split_whitespace();
    if fields.next()? != "cpu" {
        return None;
    }
    let v: Vec<u64> = fields.take(8).map(|f| f.parse().ok()).collect::<Option<_>>()?;
    (v.len() == 8).then(|| (v[7], v.iter().sum()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_steal_is_the_eighth_figure_of_the_cpu_line_and_the_total_all_eight() {
        let line = "cpu  3551131 0 375476 2086556 19874 0 8432 124542 0 0";
        assert_eq!(parse(line), Some((124542, 3551131 + 375476 + 2086556 + 19874 + 8432 + 124542)));
        assert_eq!(parse("cpu0 1 2 3 4 5 6 7 8 0 0"), None, "a CPU's own line is not the machine's");
        assert_eq!(parse("cpu  1 2 3"), None, "a kernel without steal");
    }

    #[test]
    fn a_fraction_is_between_zero_and_one() {
        let s = Steal::start();
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert!((0.0..=1.0).contains(&s.fraction()), "{}", s.summary());
    }
}
