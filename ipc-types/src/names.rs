//! Every service name of a mesh, built in one place.
//!
//! A name is `neuromesh/<mesh>/<path>`; the mesh name also selects the iceoryx2
//! `global.prefix` (see [`crate::mesh`]), so two meshes are isolated twice over.
//! Joints are 1-based.

/// The services of one mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServiceId {
    /// `joint/<i>/state`: gateway → controller i.
    JointState(u32),
    /// `joint/<i>/reference`: reference generator → controller i.
    JointReference(u32),
    /// `joint/<i>/command`: controller i → gateway.
    JointCommand(u32),
    /// `joint/<i>/wake` (event): wakes controller i (state or reference waiting).
    JointWake(u32),
    /// `joint/<i>/tune` (request-response): launcher → controller i, gain changes.
    JointTune(u32),
    /// `gateway/wake` (event): a command is waiting for the gateway.
    GatewayWake,
    /// `plant/state`: the whole plant each tick.
    PlantState,
    /// `plant/tick` (event): a plant state was published.
    PlantTick,
    /// `plant/reading`: an outside plant → gateway, each plant period.
    PlantReading,
    /// `plant/reading-event` (event): a reading was published.
    PlantReadingEvent,
    /// `plant/torques`: gateway → an outside plant, each tick.
    PlantTorques,
    /// `plant/torques-event` (event): torques were published.
    PlantTorquesEvent,
    /// `mesh/ready`: process announcements.
    Ready,
    /// `mesh/ready` (event).
    ReadyEvent,
    /// `mesh/events`: fallbacks, restarts, warm starts…
    Events,
    /// `mesh/control` (request-response): `neuromesh ctl` → launcher.
    Control,
    /// `reference/motion` (request-response): launcher → reference generator.
    Motion,
    /// `reference/setpoints`: a streaming client → reference generator.
    Setpoints,
    /// `reference/applied`: reference generator → launcher, the setpoints applied.
    Applied,
}

/// The service name of `id` in mesh `mesh`, e.g. `neuromesh/two_dof-1a2b/joint/1/state`.
pub fn service_name(mesh: &str, id: ServiceId) -> String {
    let path = match id {
        ServiceId::JointState(i) => format!("joint/{i}/state"),
        ServiceId::JointReference(i) => format!("joint/{i}/reference"),
        ServiceId::JointCommand(i) => format!("joint/{i}/command"),
        ServiceId::JointWake(i) => format!("joint/{i}/wake"),
        ServiceId::JointTune(i) => format!("joint/{i}/tune"),
        ServiceId::GatewayWake => "gateway/wake".to_string(),
        ServiceId::PlantState => "plant/state".to_string(),
        ServiceId::PlantTick => "plant/tick".to_string(),
        ServiceId::PlantReading => "plant/reading".to_string(),
        ServiceId::PlantReadingEvent => "plant/reading-event".to_string(),
        ServiceId::PlantTorques => "plant/torques".to_string(),
        ServiceId::PlantTorquesEvent => "plant/torques-event".to_string(),
        ServiceId::Ready => "mesh/ready".to_string(),
        ServiceId::ReadyEvent => "mesh/ready-event".to_string(),
        ServiceId::Events => "mesh/events".to_string(),
        ServiceId::Control => "mesh/control".to_string(),
        ServiceId::Motion => "reference/motion".to_string(),
        ServiceId::Setpoints => "reference/setpoints".to_string(),
        ServiceId::Applied => "reference/applied".to_string(),
    };
    format!("neuromesh/{mesh}/{path}")
}

/// Whether `mesh` is a usable mesh name: 1–48 characters of `[A-Za-z0-9_-]`
/// (it becomes part of file names under /dev/shm).
pub fn valid_mesh_name(mesh: &str) -> bool {
    !mesh.is_empty() && mesh.len() <= 48 && mesh.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// The iceoryx2 file prefix of a mesh: every file it creates under /dev/shm and
/// /tmp/iceoryx2 starts with it.
pub fn iceoryx2_prefix(mesh: &str) -> String {
    format!("nm_{mesh}_")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_distinct_per_joint_and_mesh() {
        let a = service_name("m1", ServiceId::JointState(1));
        assert_eq!(a, "neuromesh/m1/joint/1/state");
        assert_ne!(a, service_name("m1", ServiceId::JointState(2)));
        assert_ne!(a, service_name("m2", ServiceId::JointState(1)));
        assert_ne!(a, service_name("m1", ServiceId::JointCommand(1)));
    }

    #[test]
    fn mesh_names_are_checked() {
        assert!(valid_mesh_name("two_dof-3fa9"));
        assert!(!valid_mesh_name(""));
        assert!(!valid_mesh_name("a/b"));
        assert!(!valid_mesh_name(&"x".repeat(49)));
    }
}
