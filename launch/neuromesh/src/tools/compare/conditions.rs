//! The conditions a comparison runs under: what a real arm adds to the
//! simulated plant (docs/plant-realism.md), one at a time and all at once
//! (`real_arm`), and what a controller may be told wrong (its inertia).

use anyhow::Context;
use nm_config::{JointSection, Launch};

/// A condition: its name in the table and what it does.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub(super) struct Condition {
    pub name: &'static str,
    pub meaning: &'static str,
}

const fn c(name: &'static str, meaning: &'static str) -> Condition {
    Condition { name, meaning }
}

/// The conditions, in table order.
pub(super) const CONDITIONS: [Condition; 10] = [
    c("nominal", "the launch file as it is"),
    c("delay", "[plant] delay_ticks = 1: every command acts one period late; the controllers are not told"),
    c(
        "delay_known",
        "the same delay, every controller with a delay_ticks key told delay_ticks = 1, with the gains of a launch file \
         tuned for the delay where one is beside it (a controller with no such key, e.g. PID: as delay)",
    ),
    c("motor_lag", "[plant] motor_lag = T: a first-order torque lag of one period"),
    c("encoder_noise", "[plant] encoder_noise = 2: white noise of 2 counts RMS on every encoder"),
    c("friction", "[plant] friction_scale = 2: viscous and Coulomb friction twice the robot file's"),
    c("ripple", "[plant] torque_ripple = 0.02: the applied torque is u (1 + 0.02 sin(36 q)), cogging"),
    c("payload", "[plant] payload = the last link's mass: the last link carries twice its mass"),
    c("inertia_x2", "every controller told twice its inertia (the plant unchanged; PID: its gains scale with it)"),
    c(
        "real_arm",
        "all at once, untold: delay_ticks = 1, motor_lag = T, encoder_noise = 2, friction_scale = 2, \
         torque_ripple = 0.02",
    ),
];

/// `launch` under the condition `name`.
pub(super) fn apply(launch: &Launch, name: &str) -> anyhow::Result<Launch> {
    let mut l = launch.clone();
    let last_mass = l.robot().link.last().map_or(0.0, |link| link.mass);
    let p = &mut l.plant;
    match name {
        "nominal" => {}
        "delay" => p.delay_ticks = 1,
        "delay_known" => {
            p.delay_ticks = 1;
            for (j, joint) in l.joint.iter_mut().enumerate() {
                tell_delay(joint).with_context(|| format!("joint {}", j + 1))?;
            }
        }
        "motor_lag" => p.motor_lag = l.run.period,
        "encoder_noise" => p.encoder_noise = 2.0,
        "friction" => p.friction_scale = 2.0,
        "ripple" => p.torque_ripple = 0.02,
        "payload" => p.payload = last_mass,
        "inertia_x2" => l.scale_inertia(2.0).map_err(anyhow::Error::msg)?,
        "real_arm" => {
            p.delay_ticks = 1;
            p.motor_lag = l.run.period;
            p.encoder_noise = 2.0;
            p.friction_scale = 2.0;
            p.torque_ripple = 0.02;
        }
        other => anyhow::bail!("unknown condition {other}"),
    }
    Ok(l)
}

/// The gains section of the joint's own scheme gets `delay_ticks = 1` if
/// it has that key: told of one period of delay, whatever the scheme (one
/// with no such key, e.g. PID, is left as it is).
fn tell_delay(joint: &mut JointSection) -> anyhow::Result<()> {
    let mut v = serde_json::to_value(&*joint)?;
    let own = v.get_mut(joint.scheme.name()).and_then(|s| s.as_object_mut()).and_then(|s| s.get_mut("delay_ticks"));
    if let Some(d) = own {
        *d = 1.into();
        *joint = serde_json::from_value(v).context("its gains, told of the delay, do not read back")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nm_config::Scheme;

    fn launch(name: &str) -> Launch {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch").join(name);
        nm_runtime::load_launch(&path).unwrap()
    }

    #[test]
    fn delay_known_tells_each_joints_own_scheme_and_changes_nothing_else() {
        for file in
            ["two_dof.toml", "two_dof_dnbs.toml", "two_dof_mixed.toml", "two_dof_pid.toml", "anat_dnbc_delay.toml"]
        {
            let l = launch(file);
            let told = apply(&l, "delay_known").unwrap();
            assert_eq!(told.plant.delay_ticks, 1, "{file}");
            for (a, b) in l.joint.iter().zip(&told.joint) {
                let (mut a, mut b) = (a.clone(), b.clone());
                let own = |s| (a.scheme == s).then_some(1);
                assert_eq!(b.dnbc.and_then(|d| (d.delay_ticks == 1).then_some(1)), own(Scheme::Dnbc), "{file}");
                assert_eq!(b.dnbs.and_then(|d| (d.delay_ticks == 1).then_some(1)), own(Scheme::Dnbs), "{file}");
                for j in [&mut a, &mut b] {
                    j.dnbc.iter_mut().for_each(|d| d.delay_ticks = 0);
                    j.dnbs.iter_mut().for_each(|d| d.delay_ticks = 0);
                }
                assert_eq!(a, b, "{file}: only delay_ticks changes");
            }
        }
    }

    #[test]
    fn real_arm_is_every_plant_condition_at_once() {
        let l = launch("two_dof.toml");
        let mut each = l.clone();
        for name in ["delay", "motor_lag", "encoder_noise", "friction", "ripple"] {
            let one = apply(&l, name).unwrap();
            assert_ne!(one, l, "{name} changes the launch file");
            each = apply(&each, name).unwrap();
        }
        assert_eq!(apply(&l, "real_arm").unwrap(), each);
        assert!(CONDITIONS.iter().all(|c| apply(&l, c.name).is_ok()));
    }
}
