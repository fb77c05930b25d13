use super::*;

/// Robot files as the launch files name them (relative to launch/).
fn robots(rel: &str) -> Result<(String, String), RobotReadError> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch");
    std::fs::read_to_string(dir.join(rel))
        .map(|t| (t, rel.to_string()))
        .map_err(|error| RobotReadError { file: rel.to_string(), error })
}

fn parse(text: &str, file: &str) -> Result<Launch, LaunchError> {
    Launch::parse(text, file, &robots)
}

const GOOD: &str = include_str!("../../../../launch/two_dof.toml");
const DNBS: &str = include_str!("../../../../launch/two_dof_dnbs.toml");
const MIXED: &str = include_str!("../../../../launch/two_dof_mixed.toml");

#[test]
fn the_shipped_launch_file_parses_and_round_trips() {
    let l = parse(GOOD, "two_dof.toml").unwrap();
    assert_eq!(l.joint.len(), 2);
    assert_eq!(l.ticks(), 8000);
    let again = parse(&l.to_toml(), "resolved").unwrap();
    assert_eq!(l, again);
}

fn err_of(text: &str) -> LaunchError {
    parse(text, "f.toml").unwrap_err()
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

#[test]
fn every_shipped_two_dof_launch_file_parses_with_its_schemes() {
    let schemes = |text: &str| -> Vec<Scheme> { parse(text, "x").unwrap().joint.iter().map(|j| j.scheme).collect() };
    assert_eq!(schemes(GOOD), [Scheme::Dnbc, Scheme::Dnbc]);
    assert_eq!(schemes(DNBS), [Scheme::Dnbs, Scheme::Dnbs]);
    assert_eq!(schemes(MIXED), [Scheme::Dnbc, Scheme::Dnbs]);
}

const EKF1: &str = "ekf1 = { p0 = 0.1, q = 1e-6, r = 100.0, eta = 1.0 }";
const EKF2: &str = "ekf2 = { p0 = 1.0, q = 1e-3, r = 100.0, eta = 1.0, p_cap = 20.0 }";

fn dnbs_err(from: &str, to: &str) -> LaunchError {
    // Replace the *second* occurrence: joint 2's value.
    let i = DNBS.match_indices(from).nth(1).expect("two occurrences").0;
    parse(&format!("{}{to}{}", &DNBS[..i], &DNBS[i + from.len()..]), "d.toml").unwrap_err()
}

#[test]
fn dnbs_ranges_are_checked_per_joint_and_key() {
    let cases = [
        ("k1 = 0.9", "k1 = -1.0", "dnbs.k1"),
        ("k2 = 0.5", "k2 = 1.2", "dnbs.k2"),
        (EKF1, "ekf1 = { p0 = 0.1, q = 1e-6, r = 100.0, eta = 1.01 }", "dnbs.ekf1"),
        (EKF2, "ekf2 = { p0 = 0.0, q = 1e-3, r = 100.0, eta = 1.0 }", "dnbs.ekf2"),
        (EKF1, "ekf1 = { p0 = 0.1, q = -1e-6, r = 100.0, eta = 1.0 }", "dnbs.ekf1"),
        (EKF2, "ekf2 = { p0 = 1.0, q = 1e-3, r = 0.0, eta = 1.0 }", "dnbs.ekf2"),
        ("c2 = 2.0", "c2 = -2.0", "dnbs.c2"),
    ];
    for (from, to, key) in cases {
        let e = dnbs_err(from, to);
        assert_eq!((e.joint, e.key.as_str()), (Some(2), key), "{from} -> {to}: {e}");
        assert!(e.to_string().starts_with(&format!("d.toml: joint 2: {key}:")), "{e}");
    }
}

#[test]
fn a_missing_gain_or_section_names_the_joint() {
    let e = dnbs_err("k1 = 0.9", "");
    assert_eq!(e.joint, Some(2), "{e}");
    assert!(e.to_string().contains("missing field `k1`"), "{e}");
    // A dnbs joint with a [joint.dnbc] section only.
    let text = MIXED.replacen("scheme = \"dnbc\"", "scheme = \"dnbs\"", 1);
    let e = parse(&text, "m.toml").unwrap_err();
    assert_eq!((e.joint, e.key.as_str()), (Some(1), "dnbs"), "{e}");
}

const SERIAL: &str = include_str!("../../../../launch/anat_serial.toml");

#[test]
fn the_serial_launch_file_parses_round_trips_and_gives_the_wires() {
    let l = parse(SERIAL, "anat_serial.toml").unwrap();
    assert_eq!(l.plant.backend, Backend::Anat);
    let serial = l.plant.serial.as_ref().unwrap();
    assert_eq!((serial.port.as_str(), serial.baud, serial.max_bad_periods), (VIRTUAL_PORT, 115_200, 5));
    assert_eq!(l, parse(&l.to_toml(), "resolved").unwrap());
    let w = l.anat_wires();
    assert_eq!(w.len(), 5);
    assert_eq!(w[0].kind, nm_anat::JointKind::Prismatic);
    assert_eq!((w[0].resolution, w[0].zero, w[0].effort_limit), (1e-5, 0.9, 500.0));
    assert_eq!(w[1].kind, nm_anat::JointKind::Rotative);
    assert!((w[1].resolution - std::f64::consts::TAU / 409_600.0).abs() < 1e-18);
    // A per-joint override lands on its joint only.
    let over = parse(
        &SERIAL.replace("max_bad_periods = 5", "max_bad_periods = 5\njoint = [{}, { encoder_order = \"little\" }]"),
        "x",
    )
    .unwrap();
    let w = over.anat_wires();
    let big = nm_anat::ByteOrder::Big;
    assert_eq!((w[0].encoder_order, w[1].encoder_order, w[2].encoder_order), (big, nm_anat::ByteOrder::Little, big));
    // No byte of a frame may be 0x00: offset PWM by default, signed refused.
    assert!(w.iter().all(|w| w.pwm == nm_anat::PwmMapping::Offset));
    let e = err_of(&SERIAL.replace("max_bad_periods = 5", "max_bad_periods = 5\njoint = [{}, { pwm = \"signed\" }]"));
    assert!(e.to_string().contains("joint 2") && e.to_string().contains("0x00"), "{e}");
}

#[test]
fn serial_settings_are_checked_by_key() {
    let e = err_of(&SERIAL.replace("max_bad_periods = 5", "max_bad_periods = 0"));
    assert_eq!(e.key, "plant.serial.max_bad_periods", "{e}");
    let e = err_of(&SERIAL.replace("port = \"virtual\"", "port = \"/dev/ttyUSB0\""));
    assert_eq!(e.key, "plant.virtual", "a virtual device section with a real port: {e}");
    let e = err_of(&SERIAL.replace("backend = \"anat\"", "backend = \"sim\""));
    assert_eq!(e.key, "plant.serial", "{e}");
    let e = err_of(&SERIAL.replace("rate = 0.0, seed = 1", "rate = 1.5, seed = 1"));
    assert_eq!(e.key, "plant.virtual.faults.rate", "{e}");
    let e = err_of(&SERIAL.replace("max_bad_periods = 5", "max_bad_periods = 5\nreply_timeout = 0.01"));
    assert_eq!(e.key, "plant.serial.reply_timeout", "{e}");
    let e = err_of(&SERIAL.replace("max_bad_periods = 5", "max_bad_periods = 5\njoint = [{ pwm = \"analog\" }]"));
    assert!(e.to_string().contains("analog"), "{e}");
}

#[test]
fn a_gravity_fallback_on_a_real_anat_with_a_synthetic_model_is_warned_about() {
    let serial = include_str!("../../../../launch/anat_serial.toml");
    let virtual_device = parse(serial, "anat_serial.toml").unwrap();
    assert_eq!(virtual_device.model_warnings(), Vec::<String>::new(), "the virtual device simulates the robot file");
    let real = serial.replace("port = \"virtual\"", "port = \"/dev/ttyUSB0\"").replace(
        "[plant.virtual]\nline_rate = true       # answer at the pace of a real 115200 baud line\nfaults = { rate = 0.0, seed = 1 }",
        "",
    );
    assert_ne!(real, serial);
    let w = parse(&real, "anat_serial.toml").unwrap().model_warnings();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].starts_with("joint 1, 2, 3, 4, 5: fallback = \"gravity\""), "{}", w[0]);
    assert!(w[0].contains("robots/anat.toml") && w[0].contains("synthetic"), "{}", w[0]);
    let braking = real.replace("fallback = \"gravity\"", "fallback = \"brake\"");
    assert!(parse(&braking, "anat_serial.toml").unwrap().model_warnings().is_empty());
    let pa10 = include_str!("../../../../launch/pa10_dnbc.toml");
    assert!(parse(pa10, "pa10_dnbc.toml").unwrap().model_warnings().is_empty(), "the simulated plant is the model");
}

#[test]
fn the_realism_keys_are_range_checked_and_refused_on_the_serial_link() {
    let pa10 = include_str!("../../../../launch/pa10_dnbc.toml");
    let q0 = "q0 = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]\n";
    let with = |keys: &str| parse(&pa10.replace(q0, &format!("{q0}{keys}\n")), "pa10_dnbc.toml");
    let r = with("delay_ticks = 2\nmotor_lag = 0.003\nencoder_noise = 1.5\ntorque_ripple = 0.05\nfriction_scale = 0.5\npayload = 2.0").unwrap();
    let got = r.plant.realism();
    assert_eq!((got.delay_ticks, got.motor_lag, got.payload), (2, 0.003, 2.0));
    assert!(!got.is_ideal() && got.acts_on_signals());
    assert!(parse(pa10, "pa10_dnbc.toml").unwrap().plant.realism().is_ideal());
    for (keys, key) in [
        ("motor_lag = -0.001", "plant.motor_lag"),
        ("encoder_noise = nan", "plant.encoder_noise"),
        ("torque_ripple = 1.0", "plant.torque_ripple"),
        ("friction_scale = -1.0", "plant.friction_scale"),
        ("payload = inf", "plant.payload"),
        ("delay_ticks = 5000", "plant.delay_ticks"),
    ] {
        let e = with(keys).unwrap_err();
        assert_eq!(e.key, key, "{keys}: {e}");
    }
    let serial = include_str!("../../../../launch/anat_serial.toml");
    let e =
        parse(&serial.replace("[plant.serial]", "delay_ticks = 1\n\n[plant.serial]"), "anat_serial.toml").unwrap_err();
    assert_eq!(e.key, "plant", "{e}");
    assert!(e.to_string().contains("simulated plant only"), "{e}");
}

/// The 2-DOF launch file with `[plant]` keys appended (it has no `[plant]`).
fn two_dof_with(plant: &str) -> Result<Launch, LaunchError> {
    parse(&format!("{GOOD}\n[plant]\n{plant}\n"), "two_dof.toml")
}

const STEP: &str = "[[plant.disturbance]]\njoint = 2\nkind = \"step\"\nat = 5.0\nmagnitude = 3.0\n";

#[test]
fn disturbances_parse_round_trip_and_are_off_by_default() {
    assert!(parse(GOOD, "two_dof.toml").unwrap().plant.disturbance.is_empty());
    let noise = "[[plant.disturbance]]\njoint = 1\nkind = \"noise\"\nat = 0.0\nmagnitude = 2.0\nbandwidth = 5.0\n";
    let pulse = "[[plant.disturbance]]\njoint = 2\nkind = \"pulse\"\nat = 1.0\nmagnitude = -1.0\nduration = 0.5\n";
    let l = two_dof_with(&format!("{STEP}{noise}{pulse}")).unwrap();
    let d = &l.plant.disturbance;
    assert_eq!(d.len(), 3);
    assert_eq!((d[0].joint, d[0].kind, d[0].at, d[0].magnitude), (2, DisturbanceKind::Step, 5.0, 3.0));
    assert_eq!((d[1].kind, d[1].bandwidth, d[1].duration), (DisturbanceKind::Noise, Some(5.0), None));
    assert_eq!((d[2].kind, d[2].duration), (DisturbanceKind::Pulse, Some(0.5)));
    assert_eq!(parse(&l.to_toml(), "resolved").unwrap(), l, "the resolved file carries them");
    assert!(!l.to_toml().contains("\nlock ="), "an empty lock is not written");
}

#[test]
fn a_bad_disturbance_is_named_by_file_entry_and_key() {
    let second = |keys: &str| format!("{STEP}[[plant.disturbance]]\n{keys}\n");
    for (keys, joint, key) in [
        ("joint = 3\nkind = \"step\"\nat = 1.0\nmagnitude = 1.0", None, "plant.disturbance[2].joint"),
        ("joint = 1\nkind = \"step\"\nat = -1.0\nmagnitude = 1.0", Some(1), "plant.disturbance[2].at"),
        ("joint = 1\nkind = \"step\"\nat = 1.0\nmagnitude = inf", Some(1), "plant.disturbance[2].magnitude"),
        (
            "joint = 1\nkind = \"step\"\nat = 1.0\nmagnitude = 1.0\nduration = 1.0",
            Some(1),
            "plant.disturbance[2].duration",
        ),
        ("joint = 1\nkind = \"pulse\"\nat = 1.0\nmagnitude = 1.0", Some(1), "plant.disturbance[2].duration"),
        (
            "joint = 1\nkind = \"pulse\"\nat = 1.0\nmagnitude = 1.0\nduration = 0.0",
            Some(1),
            "plant.disturbance[2].duration",
        ),
        (
            "joint = 1\nkind = \"pulse\"\nat = 1.0\nmagnitude = 1.0\nduration = 1.0\nbandwidth = 3.0",
            Some(1),
            "plant.disturbance[2].bandwidth",
        ),
        ("joint = 1\nkind = \"noise\"\nat = 1.0\nmagnitude = 1.0", Some(1), "plant.disturbance[2].bandwidth"),
        (
            "joint = 1\nkind = \"noise\"\nat = 1.0\nmagnitude = 1.0\nbandwidth = 200.0",
            Some(1),
            "plant.disturbance[2].bandwidth",
        ),
        (
            "joint = 1\nkind = \"noise\"\nat = 1.0\nmagnitude = -1.0\nbandwidth = 5.0",
            Some(1),
            "plant.disturbance[2].magnitude",
        ),
    ] {
        let e = two_dof_with(&second(keys)).unwrap_err();
        assert_eq!((e.joint, e.key.as_str()), (joint, key), "{keys}: {e}");
        assert!(e.to_string().starts_with("two_dof.toml: "), "{e}");
    }
    let e = two_dof_with(&second("joint = 1\nkind = \"ramp\"\nat = 1.0\nmagnitude = 1.0")).unwrap_err();
    assert!(e.to_string().contains("ramp"), "an unknown kind is a parse error: {e}");
    let e = two_dof_with(&second("joint = 1\nkind = \"step\"\nat = 1.0\nmagnitude = 1.0\nsize = 2.0")).unwrap_err();
    assert!(e.to_string().contains("size"), "an unknown key is a parse error: {e}");
    let e = two_dof_with(&format!("lock = [2]\n{STEP}")).unwrap_err();
    assert_eq!((e.joint, e.key.as_str()), (Some(2), "plant.disturbance[1].joint"), "{e}");
}

#[test]
fn disturbances_and_locks_are_refused_on_the_serial_link() {
    let serial = include_str!("../../../../launch/anat_serial.toml");
    let step = STEP.replace("joint = 2", "joint = 1");
    let e = parse(&format!("{serial}\n{step}"), "anat_serial.toml").unwrap_err();
    assert_eq!(e.key, "plant.disturbance", "{e}");
    assert!(e.to_string().contains("simulated plant only"), "{e}");
    let e = parse(&serial.replace("[plant.serial]", "lock = [1]\n\n[plant.serial]"), "anat_serial.toml").unwrap_err();
    assert_eq!(e.key, "plant.lock", "{e}");
    assert!(e.to_string().contains("simulated plant only"), "{e}");
}

#[test]
fn a_lock_is_range_checked() {
    assert_eq!(two_dof_with("lock = [1]").unwrap().plant.lock, vec![1]);
    for (lock, says) in [("[3]", "1..=2"), ("[0]", "1..=2"), ("[2, 2]", "twice"), ("[1, 2]", "at least one free")] {
        let e = two_dof_with(&format!("lock = {lock}")).unwrap_err();
        assert_eq!(e.key, "plant.lock", "{lock}: {e}");
        assert!(e.message.contains(says), "{lock}: {e}");
    }
}

#[test]
fn a_compensated_delay_other_than_0_or_1_is_refused_by_key() {
    let l = parse(
        &GOOD.replace("k1 = 0.95             # position block", "delay_ticks = 1\nk1 = 0.95 # position block"),
        "two_dof.toml",
    )
    .unwrap();
    assert_eq!(l.dnbc_config(0).unwrap().delay_ticks, 1);
    let e = parse(
        &GOOD.replace("k1 = 0.95             # position block", "delay_ticks = 2\nk1 = 0.95 # position block"),
        "two_dof.toml",
    )
    .unwrap_err();
    assert_eq!((e.joint, e.key.as_str()), (Some(1), "dnbc.delay_ticks"), "{e}");
}

const WAYPOINTS: &str = include_str!("../../../../launch/two_dof_waypoints.toml");

/// The robot files, and `two_dof_waypoints.csv` replaced by `csv` when given.
fn parse_with_csv(text: &str, csv: Option<&str>) -> Result<Launch, LaunchError> {
    let load = |rel: &str| -> Result<(String, String), RobotReadError> {
        match csv {
            Some(c) if rel.ends_with(".csv") => Ok((c.to_string(), rel.to_string())),
            _ => robots(rel),
        }
    };
    Launch::parse(text, "w.toml", &load)
}

#[test]
fn the_waypoint_launch_file_reads_its_csv_inline_and_round_trips() {
    let l = parse_with_csv(WAYPOINTS, None).unwrap();
    assert!(l.reference.file.is_none(), "the resolved file carries the rows");
    assert_eq!(l.reference.waypoint.len(), 9);
    assert_eq!(l.reference.waypoint[2].dq, Some(vec![0.2, 0.3]));
    assert_eq!(l.preset(), None);
    let again = parse(&l.to_toml(), "resolved").unwrap();
    assert_eq!(l, again);
    let tr = l.trajectory();
    assert_eq!(tr.position(1, 6.0), Some(1.8));
    assert_eq!(tr.position(0, 30.0), Some(0.0), "the last row is held");
}

#[test]
fn a_waypoint_beyond_a_limit_or_out_of_order_is_refused_naming_file_line_joint_and_limit() {
    let with = |csv: &str| parse_with_csv(WAYPOINTS, Some(csv)).unwrap_err().to_string();
    let e = with("t,q1,q2\n0,0,0\n2,0.5,3.7\n");
    assert!(e.starts_with("w.toml: reference.file: two_dof_waypoints.csv: line 3: joint 2:"), "{e}");
    assert!(e.contains("outside the robot file's limits [-3.6, 3.6]"), "{e}");
    let e = with("0,0,0\n0.1,1.5,0\n");
    assert!(e.contains("line 2: joint 1:") && e.contains("velocity limit 10"), "{e}");
    let e = with("0,0,0\n2,0.5,0.5\n2,0.6,0.6\n");
    assert!(e.contains("line 3:") && e.contains("must be later than the previous row"), "{e}");
    let e = with("0,0,0\n1,0.5\n");
    assert!(e.contains("line 2:") && e.contains("expected t and 2 positions"), "{e}");
    let e = with("0,0,0,0,0\n1,0.5,0.5,0.3,0\n");
    assert!(e.contains("line 2:") && e.contains("last row must be at rest"), "{e}");
    let e = parse_with_csv(&WAYPOINTS.replace("two_dof_waypoints.csv", "missing.csv"), None).unwrap_err();
    assert!(e.to_string().contains("cannot read missing.csv"), "{e}");
}

#[test]
fn inline_waypoints_and_shapes_are_checked_by_row_and_joint() {
    let head = &GOOD[..GOOD.find("[reference]").unwrap()];
    let tail = &GOOD[GOOD.find("# Joint 1").unwrap()..];
    let with = |reference: &str| parse(&format!("{head}{reference}\n{tail}"), "i.toml");
    let rows = "[[reference.waypoint]]\nt = 0.0\nq = [0.0, 0.0]\n[[reference.waypoint]]\nt = 1.0\nq = [0.3, -4.0]\n";
    let e = with(&format!("[reference]\n{rows}")).unwrap_err();
    assert_eq!(e.key, "reference.waypoint row 2", "{e}");
    assert!(e.message.starts_with("joint 2: position -4"), "{e}");
    let three = "[[reference.waypoint]]\nt = 0.0\nq = [0.0, 0.0, 0.0]\n";
    assert!(with(&format!("[reference]\n{three}")).unwrap_err().message.contains("3 positions for a robot of 2"));
    let sine = |amp: f64| format!("[[reference.joint]]\nshape = \"sine\"\namplitude = {amp}\nfrequency = 1.0\n");
    let l = with(&format!("[reference]\n{}{}", sine(0.5), sine(0.2))).unwrap();
    assert!((l.trajectory().position(0, 1.0).unwrap() - 0.5 * 1f64.sin()).abs() < 1e-15);
    let e = with(&format!("[reference]\n{}{}", sine(0.5), sine(4.0))).unwrap_err();
    assert_eq!(e.key, "reference.joint 2", "{e}");
    assert!(e.message.contains("outside the robot file's limits"), "{e}");
    let e = with(&format!("[reference]\n{}", sine(0.5))).unwrap_err();
    assert!(e.message.contains("1 [[reference.joint]] shapes for a robot of 2"), "{e}");
    let e = with(&format!("[reference]\ntrajectory = \"two_dof\"\n{}{}", sine(0.5), sine(0.2))).unwrap_err();
    assert!(e.message.contains("exactly one of"), "{e}");
    let bad = "[[reference.joint]]\nshape = \"tanh\"\namplitude = 0.1\nfrequency = 1.0\n";
    let e = with(&format!("[reference]\n{bad}{bad}")).unwrap_err();
    assert!(e.to_string().contains("frequency"), "an unknown key of the shape is named: {e}");
}

#[test]
fn a_duration_of_zero_runs_until_stopped_and_a_negative_one_is_refused() {
    let l = parse(&GOOD.replacen("duration = 20.0", "duration = 0.0", 1), "z.toml").unwrap();
    assert!(l.until_stopped());
    assert_eq!(l.ticks(), u64::MAX);
    let e = err_of(&GOOD.replacen("duration = 20.0", "duration = -1.0", 1));
    assert_eq!(e.key, "run.duration", "{e}");
}

#[test]
fn a_gain_change_is_checked_as_the_launch_file_is_and_a_refused_one_changes_nothing() {
    use nm_control::Gain;
    let mut l = parse(GOOD, "two_dof.toml").unwrap();
    let original = l.clone();
    // Out of range, not finite, not a gain of the scheme: refused with the reason.
    let e = l.set_gain(0, "k1", 1.5).unwrap_err();
    assert!(e.contains("dnbc.k1") && e.contains("|k1| < 1"), "{e}");
    assert!(l.set_gain(0, "k1", f64::NAN).unwrap_err().contains("not a finite number"));
    let e = l.set_gain(1, "ekf2.eta", 1.5).unwrap_err();
    assert!(e.contains("dnbc.ekf2") && e.contains("eta"), "{e}");
    assert!(l.set_gain(0, "ekf1.r", 0.0).is_err());
    assert!(l.set_gain(0, "ekf1.q", -1e-9).is_err());
    let e = l.set_gain(0, "kp", 10.0).unwrap_err();
    assert!(e.contains("k1, k2, ekf1.q, ekf1.r, ekf1.eta, ekf2.q, ekf2.r, ekf2.eta"), "{e}");
    assert!(l.set_gain(0, "beta_q", 1.0).is_err(), "only the tunable gains");
    assert!(l.set_gain(2, "k1", 0.5).unwrap_err().contains("there is no joint 3"));
    assert_eq!(l, original, "a refused change changes nothing");
    // Accepted: the value it had, the new one in the section the controller is built from.
    assert_eq!(l.set_gain(1, "k2", 0.3), Ok((Gain::K2, 0.5)));
    assert_eq!((l.gain(1, Gain::K2), l.dnbc_config(1).unwrap().k2), (Some(0.3), 0.3));
    assert_eq!(l.set_gain(1, "ekf2.r", 0.02), Ok((Gain::Ekf2R, 1e-2)));
    assert_eq!(l.dnbc_config(1).unwrap().ekf2.r, 0.02);
    assert_eq!(l.gain(0, Gain::K2), original.gain(0, Gain::K2), "the other joint is untouched");
    // PID by bandwidth: the three gains of the rule, one of them changed.
    let pid = include_str!("../../../../launch/two_dof_pid.toml");
    let mut p = parse(pid, "two_dof_pid.toml").unwrap();
    let (kp, ki, kd) = p.pid_config(0).map(|c| (c.kp, c.ki, c.kd)).unwrap();
    assert!(p.set_gain(0, "k1", 0.5).unwrap_err().contains("its gains are kp, ki, kd"));
    assert!(p.set_gain(0, "kp", 0.0).unwrap_err().contains("pid.kp"));
    assert!(p.set_gain(0, "kd", -1.0).is_err());
    assert_eq!(p.set_gain(0, "ki", 2.0 * ki), Ok((Gain::Ki, ki)));
    let c = p.pid_config(0).unwrap();
    assert_eq!((c.kp, c.ki, c.kd), (kp, 2.0 * ki, kd));
    assert!(p.validate("after set").is_ok());
}

#[test]
fn the_covariance_cap_is_read_and_one_at_or_below_p0_is_refused() {
    let l = parse(DNBS, "d.toml").unwrap();
    assert_eq!(l.joint[0].dnbs.unwrap().ekf2.p_cap, 20.0);
    assert!(l.joint[0].dnbs.unwrap().ekf1.p_cap.is_infinite(), "no cap unless given");
    assert_eq!(parse(&l.to_toml(), "resolved").unwrap(), l, "round trip, the absent cap included");
    let e = err_of(&DNBS.replacen("p_cap = 20.0", "p_cap = 0.5", 1));
    assert_eq!((e.joint, e.key.as_str()), (Some(1), "dnbs.ekf2"), "{e}");
    assert!(e.message.contains("p_cap"), "{e}");
}

#[test]
fn the_control_cpu_placement_takes_the_last_cpu_of_two_or_more_and_spread_none() {
    assert_eq!(Placement::default(), Placement::ControlCpu);
    assert_eq!(Placement::ControlCpu.control_cpus(&[0, 1]), vec![1]);
    assert_eq!(Placement::ControlCpu.control_cpus(&[2, 5, 7]), vec![7]);
    assert!(Placement::ControlCpu.control_cpus(&[0]).is_empty(), "one CPU: unpinned");
    assert!(Placement::Spread.control_cpus(&[0, 1, 2, 3]).is_empty());
    let l = parse(&DNBS.replacen("[run]\n", "[run]\nplacement = \"spread\"\n", 1), "p.toml").unwrap();
    assert_eq!(l.run.placement, Placement::Spread);
    assert_eq!(parse(&l.to_toml(), "resolved").unwrap(), l, "round trip");
    assert!(parse(&DNBS.replacen("[run]\n", "[run]\nplacement = \"one\"\n", 1), "p.toml").is_err());
}

#[test]
fn hosts_place_joints_and_every_name_and_endpoint_is_checked() {
    let text = include_str!("../../../../launch/two_dof_remote.toml");
    let l = parse(text, "r.toml").unwrap();
    assert!(l.is_distributed());
    assert_eq!((l.gateway_host(), l.joint_host(0), l.joint_host(1)), (Some("a"), Some("a"), Some("b")));
    assert_eq!(l.joints_on("b").collect::<Vec<_>>(), vec![1]);
    assert_eq!(parse(&l.to_toml(), "resolved").unwrap(), l, "round trip");
    let one = parse(DNBS, "d.toml").unwrap();
    assert!(!one.is_distributed() && one.gateway_host().is_none() && one.joint_host(0).is_none());
    let refused = |from: &str, to: &str, key: &str, joint: Option<usize>| {
        assert!(text.contains(from), "{from}");
        let e = parse(&text.replacen(from, to, 1), "r.toml").unwrap_err();
        assert_eq!((e.key.as_str(), e.joint), (key, joint), "{e}");
        e.message
    };
    assert!(refused("host = \"b\"", "host = \"c\"", "host", Some(2)).contains("no [hosts.c]"));
    assert!(refused("host = \"a\"", "host = \"z\"", "run.host", None).contains("a, b"));
    assert!(refused(
        "tcp/127.0.0.1:7447\"]\n\n[hosts.b]",
        "udp/127.0.0.1:7447\"]\n\n[hosts.b]",
        "hosts.a.listen",
        None
    )
    .contains("tcp/HOST:PORT"));
    assert!(refused("[run]\n", "[run]\nwakeup = \"event\"\n", "run.wakeup", None).contains("futex"));
    let no_hosts = text[..text.find("[hosts.a]").unwrap()].to_string();
    assert!(parse(&no_hosts, "r.toml").unwrap_err().message.contains("no [hosts] table"));
}

const MUJOCO: &str = include_str!("../../../../launch/panda_mujoco.toml");

#[test]
fn the_outside_plant_launch_file_parses_and_its_section_is_checked() {
    let l = parse(MUJOCO, "panda_mujoco.toml").unwrap();
    assert_eq!(l.plant.backend, Backend::External);
    let e = l.plant.external.as_ref().unwrap();
    assert_eq!(e.command[0], "python3");
    assert_eq!((e.timeout, e.startup_timeout), (None, 30.0));
    assert_eq!(l, parse(&l.to_toml(), "resolved").unwrap());
    // The section without the backend, a timeout under two periods, an empty program.
    let e = err_of(&MUJOCO.replace("backend = \"external\"", "backend = \"sim\""));
    assert!(e.key == "plant.external" && e.to_string().contains("backend = \"external\""), "{e}");
    let e = err_of(&MUJOCO.replace("[plant.external]\n", "[plant.external]\ntimeout = 0.0015\n"));
    assert!(e.key == "plant.external.timeout" && e.to_string().contains("two periods"), "{e}");
    let e = err_of(&MUJOCO.replace("    \"python3\",", "    \" \","));
    assert_eq!(e.key, "plant.external.command", "{e}");
}

#[test]
fn the_serial_link_takes_its_echo_and_refuses_a_reply_timeout_shorter_than_the_line() {
    let l = parse(&SERIAL.replace("max_bad_periods = 5", "max_bad_periods = 5\necho = true"), "x").unwrap();
    assert!(l.plant.serial.as_ref().unwrap().echo);
    let e = err_of(&SERIAL.replace("max_bad_periods = 5", "max_bad_periods = 5\nreply_timeout = 0.001"));
    assert_eq!(e.key, "plant.serial.reply_timeout", "{e}");
}
