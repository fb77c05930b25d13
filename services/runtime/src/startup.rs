//! Waiting for something during start-up (a process to announce itself, a
//! tty to appear, the first reference windows): one loop with a deadline and
//! the stop signal, instead of one hand-rolled copy per wait.

use std::time::Duration;

use crate::{monotonic_ns, stop_requested, until};

/// Why a start-up wait ended without what it waited for.
#[derive(Debug)]
pub enum WaitEnd {
    /// The timeout passed.
    TimedOut(Duration),
    /// SIGINT or SIGTERM arrived.
    Stopped,
    /// A try failed.
    Failed(anyhow::Error),
}

impl std::fmt::Display for WaitEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WaitEnd::TimedOut(d) => write!(f, "not within {} s", d.as_secs_f64()),
            WaitEnd::Stopped => f.write_str("stopped by a signal"),
            WaitEnd::Failed(e) => write!(f, "{e:#}"),
        }
    }
}

impl std::error::Error for WaitEnd {}

/// Try `attempt` until it yields a value, at most `timeout` long; between
/// tries `pause(left)` waits (a short sleep, see [`sleep_for`], or an event
/// wait bounded by the time left). A stop signal ends the wait at the next try.
pub fn wait_for<T>(
    timeout: Duration,
    mut pause: impl FnMut(Duration),
    mut attempt: impl FnMut() -> anyhow::Result<Option<T>>,
) -> Result<T, WaitEnd> {
    let give_up = monotonic_ns() + timeout.as_nanos() as u64;
    loop {
        if let Some(v) = attempt().map_err(WaitEnd::Failed)? {
            return Ok(v);
        }
        if stop_requested() {
            return Err(WaitEnd::Stopped);
        }
        let now = monotonic_ns();
        if now >= give_up {
            return Err(WaitEnd::TimedOut(timeout));
        }
        pause(until(give_up, now));
    }
}

/// A pause for [`wait_for`]: sleep `every` (or what is left, if less).
pub fn sleep_for(every: Duration) -> impl FnMut(Duration) {
    move |left| std::thread::sleep(every.min(left))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yields_the_value_or_times_out() {
        let mut tries = 0;
        let v = wait_for(Duration::from_secs(5), sleep_for(Duration::from_millis(1)), || {
            tries += 1;
            Ok((tries == 3).then_some(tries))
        });
        assert_eq!(v.unwrap(), 3);
        let t0 = monotonic_ns();
        let r: Result<(), _> = wait_for(Duration::from_millis(20), sleep_for(Duration::from_millis(5)), || Ok(None));
        assert!(matches!(r, Err(WaitEnd::TimedOut(_))), "{r:?}");
        assert!(monotonic_ns() - t0 >= 20_000_000);
        let r: Result<(), _> =
            wait_for(Duration::from_secs(5), sleep_for(Duration::from_millis(1)), || anyhow::bail!("broken"));
        assert_eq!(r.unwrap_err().to_string(), "broken");
    }
}
