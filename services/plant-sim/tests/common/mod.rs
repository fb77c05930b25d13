//! What the simulated plant's tests share.

use nm_config::Launch;

/// The 2-DOF launch file with `plant` appended as its `[plant]` section.
pub fn two_dof(plant: &str) -> Launch {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch");
    let text = std::fs::read_to_string(dir.join("two_dof.toml")).unwrap() + "\n[plant]\n" + plant;
    let load = |rel: &str| -> Result<(String, String), nm_config::RobotReadError> {
        Ok((std::fs::read_to_string(dir.join(rel)).unwrap(), rel.to_string()))
    };
    Launch::parse(&text, "two_dof.toml", &load).unwrap()
}
