//! The Zenoh key expressions of a mesh across hosts, built in one place
//! (like `ipc_types::names` for the iceoryx2 services).

/// The keys under `neuromesh/<mesh>/`.
pub struct Keys {
    root: String,
}

impl Keys {
    pub fn new(mesh: &str) -> Self {
        Self { root: format!("neuromesh/{mesh}") }
    }

    /// `neuromesh/<mesh>`.
    pub fn root(&self) -> &str {
        &self.root
    }

    /// Joint `j`'s state (gateway's host → the controller's).
    pub fn state(&self, j: u32) -> String {
        format!("{}/joint/{j}/state", self.root)
    }

    /// Joint `j`'s reference windows (gateway's host → the controller's).
    pub fn reference(&self, j: u32) -> String {
        format!("{}/joint/{j}/reference", self.root)
    }

    /// Joint `j`'s commands (the controller's host → the gateway's).
    pub fn command(&self, j: u32) -> String {
        format!("{}/joint/{j}/command", self.root)
    }

    /// Every joint's commands.
    pub fn commands(&self) -> String {
        format!("{}/joint/*/command", self.root)
    }

    /// Liveliness: joint `j`'s controller is up and announced on its host.
    pub fn ready(&self, j: u32) -> String {
        format!("{}/ready/{j}", self.root)
    }

    /// Every joint's readiness.
    pub fn readiness(&self) -> String {
        format!("{}/ready/*", self.root)
    }

    /// Liveliness: `host`'s bridge is up (and its link with this one).
    pub fn host(&self, host: &str) -> String {
        format!("{}/host/{host}", self.root)
    }

    /// Every host's liveliness.
    pub fn hosts(&self) -> String {
        format!("{}/host/*", self.root)
    }

    /// The gateway's host's run is over (`"completed"` or `"stopped"`): every
    /// other host ends its share.
    pub fn end(&self) -> String {
        format!("{}/end", self.root)
    }

    /// `host`'s mesh events (its controllers' starts, exits, gain changes).
    pub fn events(&self, host: &str) -> String {
        format!("{}/events/{host}", self.root)
    }

    /// Every host's events.
    pub fn all_events(&self) -> String {
        format!("{}/events/*", self.root)
    }

    /// The number in `…/joint/<j>/…` or `…/ready/<j>`, and the last path
    /// element of `…/host/<name>`.
    pub fn joint_of(key: &str) -> Option<u32> {
        let mut parts = key.rsplit('/');
        let last = parts.next()?;
        last.parse().ok().or_else(|| parts.next()?.parse().ok())
    }

    /// The host name of a `…/host/<name>` key.
    pub fn host_of(key: &str) -> Option<&str> {
        key.rsplit_once("/host/").map(|(_, h)| h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_names_its_joint_and_host() {
        let k = Keys::new("m");
        assert_eq!(Keys::joint_of(&k.command(7)), Some(7));
        assert_eq!(Keys::joint_of(&k.ready(3)), Some(3));
        assert_eq!(Keys::joint_of(&k.state(12)), Some(12));
        assert_eq!(Keys::host_of(&k.host("b")), Some("b"));
        assert_eq!(Keys::joint_of("neuromesh/m/joint/x/command"), None);
    }
}
