//! A robot from its URDF against Pinocchio 4.1.0 (issue 27): the UR5, the
//! Franka Panda (fingers locked) and a double pendulum of PyPI
//! `example-robot-data` 6.0.0, six cases each of RNEA torque, the full mass
//! matrix and gravity (tests/data/README-urdf.md says how they were made).
//! Rigid bodies only: Pinocchio's reference has no armature or friction.

use std::collections::BTreeMap;

use nm_config::urdf::{self, ChainSpec, JointOverlay, Overlay};
use nm_dynamics::Dynamics;

const CASES: &str = include_str!("data/pinocchio-urdf.json");

/// `|a - b| <= rel * max(1, |b|)`, as the dynamics crate's own checks.
fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1.0)
}

fn file(name: &str) -> (String, String) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = match name {
        "double_pendulum" => root.join("services/config/tests/data/double_pendulum.urdf"),
        "ur5" => root.join("launch/robots/ur5_robot.urdf"),
        "panda" => root.join("launch/robots/panda.urdf"),
        _ => unreachable!(),
    };
    (std::fs::read_to_string(&path).unwrap(), path.display().to_string())
}

#[test]
fn the_fixture_arms_match_pinocchio_to_1e_9() {
    let all: serde_json::Value = serde_json::from_str(CASES).unwrap();
    for (arm, v) in all["arms"].as_object().unwrap() {
        let (text, name) = file(arm);
        let joints: Vec<&str> = v["joints"].as_array().unwrap().iter().map(|j| j.as_str().unwrap()).collect();
        // The double pendulum's <limit> is all zeros: its range and drive from an overlay.
        let mut overlay = Overlay::default();
        if arm == "double_pendulum" {
            let o = JointOverlay {
                position_limits: Some([-3.2, 3.2]),
                effort_limit: Some(1.0),
                velocity_limit: Some(10.0),
                ..JointOverlay::default()
            };
            overlay.joint = joints.iter().map(|j| (j.to_string(), o.clone())).collect();
        }
        let spec = ChainSpec { tip: v["tip"].as_str().unwrap().to_string(), root: None, locked: BTreeMap::new() };
        let robot = urdf::robot(&text, &name, &spec, &overlay, "overlay").unwrap_or_else(|e| panic!("{e}"));
        let names: Vec<&str> = robot.link.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(names, joints, "{arm}: the chain's joints, root to tip");
        let chain = robot.chain().unwrap().without_armature_and_friction();
        let n = chain.dof();
        let cases = v["cases"].as_array().unwrap();
        assert_eq!(cases.len(), 6, "{arm}");
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        for (k, c) in cases.iter().enumerate() {
            let get =
                |key: &str| -> Vec<f64> { c[key].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
            let (q, dq, ddq) = (get("q"), get("dq"), get("ddq"));
            let (mut tau, mut g, mut m) = (vec![0.0; n], vec![0.0; n], vec![0.0; n * n]);
            chain.rnea(&q, &dq, &ddq, &mut tau);
            chain.gravity(&q, &mut g);
            chain.crba(&q, &mut m);
            let m_want: Vec<f64> = c["M"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
                .collect();
            for (what, got, want) in [("tau", &tau, &get("tau")), ("g", &g, &get("g")), ("M", &m, &m_want)] {
                for (i, (a, b)) in got.iter().zip(want.iter()).enumerate() {
                    worst = worst.max((a - b).abs() / b.abs().max(1.0));
                    scale = scale.max(b.abs());
                    assert!(close(*a, *b, 1e-9), "{arm} case {k} {what}[{i}]: {a:.15e}, Pinocchio {b:.15e}");
                }
            }
        }
        println!("{arm}: {n} joints, worst difference {worst:.1e} (relative, values up to {scale:.1})");
    }
}

/// The UR5 file with `from` replaced by `to` (once; it must be there).
fn ur5_with(from: &str, to: &str) -> String {
    let (text, _) = file("ur5");
    assert!(text.contains(from), "{from:?} is not in the UR5 file");
    text.replacen(from, to, 1)
}

fn refusal(text: &str, tip: &str, root: Option<&str>) -> String {
    let spec = ChainSpec { tip: tip.to_string(), root: root.map(str::to_string), locked: BTreeMap::new() };
    let e = urdf::robot(text, "arm.urdf", &spec, &Overlay::default(), "arm.overlay.toml").unwrap_err().to_string();
    assert!(e.starts_with("arm.urdf: "), "the error must name the file: {e}");
    e
}

/// A refusal case: what is wrong, the file, the tip, the root, what the message must name.
type Refusal<'a> = (&'a str, String, &'a str, Option<&'a str>, &'a [&'a str]);

#[test]
fn what_a_chain_cannot_be_is_refused_naming_the_file_and_the_link_or_joint() {
    const FOREARM_INERTIAL: &str = r#"    <inertial>
      <mass value="2.275"/>
      <origin rpy="0 0 0" xyz="0.0 0.0 0.25"/>
      <inertia ixx="0.049443313556" ixy="0.0" ixz="0.0" iyy="0.049443313556" iyz="0.0" izz="0.004095"/>
    </inertial>
"#;
    const ELBOW_LIMIT: &str = r#"    <limit effort="150.0" lower="-3.14159265359" upper="3.14159265359" velocity="3.15"/>
"#;
    let cases: [Refusal; 8] = [
        ("no <inertial>", ur5_with(FOREARM_INERTIAL, ""), "ee_link", None, &["link \"forearm_link\"", "no <inertial>"]),
        (
            "inertia not positive definite",
            ur5_with(r#"ixx="0.049443313556""#, r#"ixx="-0.049443313556""#),
            "ee_link",
            None,
            &["link \"forearm_link\"", "not positive definite"],
        ),
        ("no <limit>", ur5_with(ELBOW_LIMIT, ""), "ee_link", None, &["joint \"elbow_joint\"", "no <limit>"]),
        (
            "tip not below the root",
            file("ur5").0,
            "shoulder_link",
            Some("forearm_link"),
            &["\"shoulder_link\"", "not a descendant of the root \"forearm_link\""],
        ),
        (
            "a closed loop",
            ur5_with(
                "  <joint name=\"wrist_1_joint\"",
                "  <joint name=\"loop\" type=\"fixed\"><parent link=\"wrist_2_link\"/><child link=\"forearm_link\"/></joint>\n  <joint name=\"wrist_1_joint\"",
            ),
            "ee_link",
            None,
            &["link \"forearm_link\"", "closed loop", "\"loop\""],
        ),
        (
            "a mimic joint",
            ur5_with(ELBOW_LIMIT, &format!("{ELBOW_LIMIT}    <mimic joint=\"shoulder_lift_joint\"/>\n")),
            "ee_link",
            None,
            &["joint \"elbow_joint\"", "mimic"],
        ),
        (
            "a floating joint",
            ur5_with(r#"<joint name="wrist_1_joint" type="revolute">"#, r#"<joint name="wrist_1_joint" type="floating">"#),
            "ee_link",
            None,
            &["joint \"wrist_1_joint\"", "floating"],
        ),
        (
            "a planar joint",
            ur5_with(r#"<joint name="wrist_1_joint" type="revolute">"#, r#"<joint name="wrist_1_joint" type="planar">"#),
            "ee_link",
            None,
            &["joint \"wrist_1_joint\"", "planar"],
        ),
    ];
    for (what, text, tip, root, want) in cases {
        let e = refusal(&text, tip, root);
        println!("{what}: {e}");
        for w in want {
            assert!(e.contains(w), "{what}: {w:?} not in: {e}");
        }
    }
}

#[test]
fn a_torque_limit_the_urdf_lacks_comes_from_the_overlay_and_is_asked_for_by_name() {
    let text =
        ur5_with(r#"<limit effort="150.0" lower="-3.14159265359""#, r#"<limit effort="0" lower="-3.14159265359""#);
    let e = refusal(&text, "ee_link", None);
    assert!(e.contains("joint \"elbow_joint\"") && e.contains("effort_limit") && e.contains("arm.overlay.toml"), "{e}");
    let overlay = Overlay::parse(
        "name = \"ur5\"\n[joint.elbow_joint]\neffort_limit = 120.0\narmature = 0.25\nencoder_counts_per_rev = 4096\n",
        "arm.overlay.toml",
    )
    .unwrap();
    let spec = ChainSpec { tip: "ee_link".into(), root: None, locked: BTreeMap::new() };
    let robot = urdf::robot(&text, "arm.urdf", &spec, &overlay, "arm.overlay.toml").unwrap();
    let elbow = &robot.link[2];
    assert_eq!((robot.name.as_str(), elbow.name.as_str()), ("ur5", "elbow_joint"));
    assert_eq!((elbow.effort_limit, elbow.armature, elbow.encoder_counts_per_rev), (120.0, 0.25, Some(4096.0)));
    // A key for a joint the chain does not have is refused, naming the overlay.
    let bad = Overlay::parse("[joint.elbow]\narmature = 1.0\n", "arm.overlay.toml").unwrap();
    let e = urdf::robot(&text, "arm.urdf", &spec, &bad, "arm.overlay.toml").unwrap_err().to_string();
    assert!(e.starts_with("arm.overlay.toml: ") && e.contains("[joint.elbow]"), "{e}");
}

#[test]
fn a_robot_from_a_urdf_survives_its_toml_round_trip() {
    // The launcher hands its children the resolved launch file, the robot
    // inline as TOML: the same chain, to the bit.
    let (text, name) = file("panda");
    let spec = ChainSpec { tip: "panda_link8".into(), root: None, locked: BTreeMap::new() };
    let robot = urdf::robot(&text, &name, &spec, &Overlay::default(), "overlay").unwrap();
    let again = nm_config::RobotFile::parse(&toml::to_string(&robot).unwrap(), "inline").unwrap();
    assert_eq!(again, robot);
}

/// The arm the viewer draws is the model's frames (`frame_origins`): the
/// UR5 at q = 0 is the textbook stretched-out pose, its wrist 3 joint at
/// (0.81725, 0.10915, -0.005491) m (the URDF's offsets: 0.425 + 0.39225 along
/// x, 0.13585 - 0.1197 + 0.093 along y, 0.089159 - 0.09465 along z).
#[test]
fn the_ur5_at_zero_stands_where_its_geometry_says() {
    let (text, name) = file("ur5");
    let spec = ChainSpec { tip: "ee_link".into(), root: None, locked: BTreeMap::new() };
    let chain = urdf::robot(&text, &name, &spec, &Overlay::default(), "overlay").unwrap().chain().unwrap();
    let mut o = [[0.0; 3]; 6];
    chain.frame_origins(&[0.0; 6], &mut o);
    let want = [0.81725, 0.10915, -0.005491];
    for (a, b) in o[5].iter().zip(want) {
        assert!((a - b).abs() < 1e-9, "wrist 3 at {:?}, want {want:?}", o[5]);
    }
    assert!((o[0][2] - 0.089159).abs() < 1e-12 && o[0][0].abs() < 1e-12, "shoulder pan at {:?}", o[0]);
}
