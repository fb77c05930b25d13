use super::*;
use ipc_types::joint_mode;

fn drive(fallback: Fallback) -> JointDrive {
    JointDrive { limit: 10.0, fallback, kp: 100.0, kd: 5.0 }
}

#[test]
fn commands_are_limited_and_a_miss_engages_the_fallback_at_once() {
    let mut m = CommandMixer::new(&[drive(Fallback::Hold), drive(Fallback::Zero)], 0, 3, 0.1);
    assert_eq!(m.select(0, Some(20.0), 0.0, 0.0, f64::NAN).u, 10.0);
    let a = m.select(0, None, 0.0, 0.0, f64::NAN);
    assert_eq!((a.u, a.mode, a.transition), (10.0, joint_mode::FALLBACK, Transition::FallbackEngaged));
    assert_eq!(
        m.select(0, Some(f64::NAN), 0.0, 0.0, f64::NAN).transition,
        Transition::None,
        "NaN is a miss, engaged already"
    );
    assert_eq!(m.misses(0), 2);
    // The other joint is untouched by joint 0's fallback.
    assert_eq!(m.select(1, Some(-0.5), 0.0, 0.0, f64::NAN).mode, joint_mode::CONTROLLER);
}

#[test]
fn brake_holds_position_on_top_of_the_held_torque() {
    let mut m = CommandMixer::new(&[drive(Fallback::Brake)], 0, 3, 1.0);
    m.select(0, Some(4.0), 0.5, 0.0, f64::NAN);
    // Engaged at q = 0.5: no step at entry.
    assert_eq!(m.select(0, None, 0.5, 0.0, f64::NAN).u, 4.0);
    // Drifted 0.01 rad up, moving up at 0.2 rad/s: pushed back down.
    let u = m.select(0, None, 0.51, 0.2, f64::NAN).u;
    assert!((u - (4.0 - 100.0 * 0.01 - 5.0 * 0.2)).abs() < 1e-12, "{u}");
}

#[test]
fn gravity_fallback_uses_the_model_and_slews_into_it() {
    let mut m = CommandMixer::new(&[drive(Fallback::Gravity)], 0, 3, 0.1);
    m.select(0, Some(0.0), 0.0, 0.0, 6.0);
    // Target g = 6, but at most 1 N m (0.1 x limit) per tick.
    assert_eq!(m.select(0, None, 0.0, 0.0, 6.0).u, 1.0);
    assert_eq!(m.select(0, None, 0.0, 0.0, 6.0).u, 2.0);
    assert!(m.needs_gravity(0));
}

#[test]
fn control_comes_back_after_valid_commands_without_a_bump() {
    let (limit, step) = (10.0, 0.05);
    let mut m = CommandMixer::new(&[drive(Fallback::Hold)], 0, 3, step);
    m.select(0, Some(-6.0), 0.0, 0.0, f64::NAN);
    for _ in 0..5 {
        m.select(0, None, 0.0, 0.0, f64::NAN);
    }
    let mut last = -6.0;
    let mut restored_at = None;
    for k in 0..100 {
        let a = m.select(0, Some(6.0), 0.0, 0.0, f64::NAN);
        assert!((a.u - last).abs() <= step * limit + 1e-12, "tick {k}: step {} > bound", a.u - last);
        last = a.u;
        if k < 3 {
            assert_eq!(a.u, -6.0, "listening: the fallback still drives");
        }
        if a.transition == Transition::ControlRestored {
            restored_at = Some(k);
            break;
        }
    }
    // 3 listening ticks, then 12 N m at 0.5 N m per tick.
    assert_eq!(restored_at, Some(3 + 24 - 1));
    assert_eq!(m.select(0, Some(5.0), 0.0, 0.0, f64::NAN).u, 5.0, "the controller drives again");
    assert_eq!(m.fallback_ticks(0), 5 + 3 + 23 + 1);
}

#[test]
fn a_miss_while_listening_restarts_the_count() {
    let mut m = CommandMixer::new(&[drive(Fallback::Hold)], 0, 3, 1.0);
    m.select(0, Some(1.0), 0.0, 0.0, f64::NAN);
    m.select(0, None, 0.0, 0.0, f64::NAN);
    m.select(0, Some(2.0), 0.0, 0.0, f64::NAN);
    m.select(0, Some(2.0), 0.0, 0.0, f64::NAN);
    m.select(0, None, 0.0, 0.0, f64::NAN);
    for _ in 0..3 {
        assert_eq!(m.select(0, Some(2.0), 0.0, 0.0, f64::NAN).mode, joint_mode::FALLBACK);
    }
    assert_eq!(m.select(0, Some(2.0), 0.0, 0.0, f64::NAN).transition, Transition::ControlRestored);
}

#[test]
fn a_short_miss_holds_the_torque_and_the_controller_takes_over_at_once() {
    let mut m = CommandMixer::new(&[drive(Fallback::Brake)], 2, 3, 0.1);
    m.select(0, Some(4.0), 0.5, 0.0, f64::NAN);
    let a = m.select(0, None, 0.6, 1.0, f64::NAN);
    assert_eq!((a.u, a.mode, a.transition), (4.0, joint_mode::FALLBACK, Transition::FallbackEngaged));
    assert_eq!(m.select(0, None, 0.7, 1.0, f64::NAN).u, 4.0, "still within the grace: held");
    let back = m.select(0, Some(-3.0), 0.8, 1.0, f64::NAN);
    assert_eq!((back.u, back.mode, back.transition), (-3.0, joint_mode::CONTROLLER, Transition::ControlRestored));
    // A longer outage: past the grace the brake law engages (PD about where the grace ended).
    m.select(0, None, 0.8, 0.0, f64::NAN);
    m.select(0, None, 0.8, 0.0, f64::NAN);
    let braking = m.select(0, None, 0.8, 0.0, f64::NAN);
    assert_eq!(braking.mode, joint_mode::FALLBACK);
    let fb = m.select(0, None, 0.9, 0.0, f64::NAN).u;
    assert!(fb < -3.0, "brake pushes back toward 0.8: {fb}");
    assert_eq!(
        m.select(0, Some(-3.0), 0.9, 0.0, f64::NAN).mode,
        joint_mode::FALLBACK,
        "now it must earn the joint back"
    );
}

#[test]
fn the_plant_fault_kinds_are_the_wire_codes() {
    use ipc_types::plant_fault as wire;
    use nm_plant::FaultKind::*;
    let pairs = [
        (Integration, wire::INTEGRATION),
        (LinkLost, wire::LINK_LOST),
        (BadPeriods, wire::BAD_PERIODS),
        (Workspace, wire::WORKSPACE),
        (LimitSwitch, wire::LIMIT_SWITCH),
        (EncoderStuck, wire::ENCODER_STUCK),
        (NonFiniteCommand, wire::NON_FINITE_COMMAND),
        (Silent, wire::SILENT),
        (Protocol, wire::PROTOCOL),
        (Other, wire::OTHER),
    ];
    for (kind, code) in pairs {
        assert_eq!(kind.code(), code, "{kind:?}");
        assert_ne!(wire::describe(code), "unknown plant fault", "{kind:?} has no description");
    }
}
