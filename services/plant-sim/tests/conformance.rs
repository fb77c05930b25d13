//! The simulated plant passes the plant conformance suite (nm-plant), bare
//! and with every realism effect, a disturbance and a locked joint stacked on.

use nm_config::Launch;

mod common;
use common::two_dof;
use nm_plant::conformance::{check, Subject};
use nm_plant::{Plant, Readings};

struct Sim(Launch);

impl Subject for Sim {
    type P = Box<dyn Plant>;
    fn make(&mut self) -> Self::P {
        nm_plant_sim::open(&self.0).unwrap()
    }
    /// A torque no integration survives.
    fn break_it(&mut self, p: &mut Self::P) {
        let mut r = Readings::new(p.joints());
        p.read(&mut r).unwrap();
        let _ = p.write(&vec![1e300; p.joints()]);
    }
}

#[test]
fn the_simulated_plant_conforms() {
    check(&mut Sim(two_dof("")));
}

#[test]
fn the_simulated_plant_with_every_effect_stacked_on_conforms() {
    let effects = "delay_ticks = 1\nmotor_lag = 0.0025\nencoder_noise = 2\ntorque_ripple = 0.02\nfriction_scale = 2\n\
                   payload = 0.5\nlock = [1]\n[[plant.disturbance]]\njoint = 2\nkind = \"step\"\nat = 0.1\nmagnitude = 1.0\n";
    check(&mut Sim(two_dof(effects)));
}
