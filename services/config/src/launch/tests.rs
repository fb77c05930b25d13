use super::*;

const GOOD: &str = include_str!("../../../../launch/two_dof.toml");

#[test]
fn the_shipped_launch_file_parses_and_round_trips() {
    let l = Launch::parse(GOOD, "two_dof.toml").unwrap();
    assert_eq!(l.joint.len(), 2);
    assert_eq!(l.ticks(), 8000);
    let again = Launch::parse(&l.to_toml(), "resolved").unwrap();
    assert_eq!(l, again);
}

fn err_of(text: &str) -> LaunchError {
    Launch::parse(text, "f.toml").unwrap_err()
}

#[test]
fn bad_values_are_named_by_file_joint_and_key() {
    let e = err_of(&GOOD.replacen("k1 = 0.95", "k1 = 1.0", 1));
    assert_eq!((e.joint, e.key.as_str()), (Some(1), "dnbc.k1"), "{e}");
    assert!(e.to_string().starts_with("f.toml: joint 1: dnbc.k1:"), "{e}");
    let e = err_of(&GOOD.replacen("eta = 1.0", "eta = 0.0", 1));
    assert_eq!((e.joint, e.key.as_str()), (Some(1), "dnbc.ekf1"), "{e}");
    let e = err_of(&GOOD.replacen("period = 0.0025", "period = -1.0", 1));
    assert_eq!(e.key, "run.period");
}

#[test]
fn unknown_scheme_and_keys_are_refused() {
    let e = err_of(&GOOD.replacen("scheme = \"dnbc\"", "scheme = \"pid\"", 1));
    assert!(e.to_string().contains("pid"), "{e}");
    let e = err_of(&GOOD.replacen("k2 = 0.5", "k2 = 0.5\nkk = 1", 1));
    assert!(e.to_string().contains("kk"), "{e}");
}

#[test]
fn u0_may_not_exceed_the_actuator() {
    let e = err_of(&GOOD.replacen("scheme = \"dnbc\"", "scheme = \"dnbc\"\nu0 = 151.0", 1));
    assert_eq!((e.joint, e.key.as_str()), (Some(1), "u0"), "{e}");
}
