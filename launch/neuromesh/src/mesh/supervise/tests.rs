//! The restart policy's rules, in-process: no process, no clock.

use super::*;

fn policy(backoff: f64, max_backoff: f64, limit: u32) -> Restart {
    Restart { policy: RestartPolicy::OnFailure, backoff, max_backoff, limit }
}

/// One second (ns).
const S: u64 = 1_000_000_000;
/// Up this long: far from stable.
const BRIEF_NS: u64 = S / 1000;

/// The waits of `exits` exits in a row, each after `up_ns` up, counting the
/// restarts as `poll` does; they end at the first None (the limit).
fn waits(p: &Restart, exits: usize, up_ns: u64) -> Vec<f64> {
    let (mut backoff, mut restarts) = (p.backoff, 0);
    let mut out = Vec::new();
    for _ in 0..exits {
        let Some(w) = restart_wait(p, restarts, up_ns, &mut backoff) else { break };
        out.push(w);
        restarts += 1;
    }
    out
}

#[test]
fn each_restart_waits_twice_as_long_up_to_max_backoff() {
    assert_eq!(waits(&policy(0.1, 2.0, 100), 8, BRIEF_NS), [0.1, 0.2, 0.4, 0.8, 1.6, 2.0, 2.0, 2.0]);
    // A cap that is not a doubling of the first wait is reached exactly, and kept.
    assert_eq!(waits(&policy(0.25, 0.75, 100), 4, BRIEF_NS), [0.25, 0.5, 0.75, 0.75]);
    // No back-off at all stays none.
    assert_eq!(waits(&policy(0.0, 2.0, 100), 3, BRIEF_NS), [0.0, 0.0, 0.0]);
}

#[test]
fn a_process_up_over_10_s_starts_over_at_the_initial_backoff() {
    let p = policy(0.1, 2.0, 100);
    let mut backoff = p.backoff;
    for (restarts, want) in [0.1, 0.2, 0.4].into_iter().enumerate() {
        assert_eq!(restart_wait(&p, restarts as u32, BRIEF_NS, &mut backoff), Some(want));
    }
    // Up just under 10 s: not stable yet, the doubling goes on.
    assert_eq!(restart_wait(&p, 3, 10 * S - 1, &mut backoff), Some(0.8));
    // Up just over 10 s: the first wait again, and doubling from there.
    assert_eq!(restart_wait(&p, 4, 10 * S + 1, &mut backoff), Some(0.1));
    assert_eq!(restart_wait(&p, 5, BRIEF_NS, &mut backoff), Some(0.2));
}

#[test]
fn after_limit_restarts_the_next_exit_is_the_end() {
    for limit in [0, 1, 3, 10] {
        let p = policy(0.1, 2.0, limit);
        assert_eq!(waits(&p, 50, BRIEF_NS).len(), limit as usize, "limit {limit}");
        // Stable or not, the limit holds: the restarts of a run are never forgiven.
        assert_eq!(waits(&p, 50, 20 * S).len(), limit as usize, "limit {limit}, every run stable");
        let mut backoff = p.backoff;
        assert_eq!(restart_wait(&p, limit, BRIEF_NS, &mut backoff), None);
        assert_eq!(backoff, p.backoff, "a refused restart leaves the back-off as it was");
    }
}

#[test]
fn a_remote_joint_is_given_up_after_the_sum_of_its_backoffs() {
    let sup = Supervisor { procs: vec![], mesh: "m".into(), launch: PathBuf::new() };
    let p = policy(0.1, 2.0, 10);
    // The waits of its 10 restarts: 0.1 + 0.2 + 0.4 + 0.8 + 1.6 + 5 × 2.0 = 13.1 s.
    let budget: f64 = waits(&p, 10, BRIEF_NS).iter().sum();
    assert!((budget - 13.1).abs() < 1e-9, "{budget}");
    let mut joint = Proc::new("joint 1", "joint", 1, vec![], p);
    (joint.remote, joint.host, joint.lost_since, joint.restarts) = (true, Some("b".into()), Some(0), 1);
    let at = |s: f64| (s * 1e9) as u64;
    assert!(sup.remote_given_up(&joint, at(13.0)).is_none(), "13.0 s down, under the 13.1 s budget");
    assert!(matches!(sup.remote_given_up(&joint, at(13.2)), Some(Happening::Fatal(_))));
    // More link losses than the limit allows restarts ends it at once.
    joint.restarts = 11;
    assert!(matches!(sup.remote_given_up(&joint, at(0.5)), Some(Happening::Fatal(_))));
    // Never: at once.
    joint.restarts = 1;
    joint.policy.policy = RestartPolicy::Never;
    assert!(matches!(sup.remote_given_up(&joint, 0), Some(Happening::Fatal(_))));
}
