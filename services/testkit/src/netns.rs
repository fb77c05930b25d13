//! Two network namespaces joined by a veth pair: two machines on one, for
//! the tests and the bench of a mesh across hosts (docs/distributed.md).
//! Needs root (CAP_NET_ADMIN) and iproute2's `ip`.

/// The namespaces (host a's end `va`, host b's `vb`), removed on drop.
pub struct Netns {
    pub a: String,
    pub b: String,
    va: String,
    /// Host a's address on the pair.
    pub addr_a: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let o = std::process::Command::new("ip").args(args).output().map_err(|e| format!("cannot run ip: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim()))
    }
}

impl Netns {
    /// Make them (named after this process and `tag`, 0–9); Err says what failed.
    pub fn create(tag: u32) -> Result<Self, String> {
        let id = (std::process::id() % 1_000) * 10 + tag % 10;
        let net = format!("10.213.{}", id % 250);
        let n =
            Self { a: format!("nma{id}"), b: format!("nmb{id}"), va: format!("nva{id}"), addr_a: format!("{net}.1") };
        let vb = format!("nvb{id}");
        let (cidr_a, cidr_b) = (format!("{net}.1/24"), format!("{net}.2/24"));
        let steps: Vec<Vec<&str>> = vec![
            vec!["netns", "add", &n.a],
            vec!["netns", "add", &n.b],
            vec!["link", "add", &n.va, "type", "veth", "peer", "name", &vb],
            vec!["link", "set", &n.va, "netns", &n.a],
            vec!["link", "set", &vb, "netns", &n.b],
            vec!["-n", &n.a, "addr", "add", &cidr_a, "dev", &n.va],
            vec!["-n", &n.b, "addr", "add", &cidr_b, "dev", &vb],
            vec!["-n", &n.a, "link", "set", &n.va, "up"],
            vec!["-n", &n.b, "link", "set", &vb, "up"],
            vec!["-n", &n.a, "link", "set", "lo", "up"],
            vec!["-n", &n.b, "link", "set", "lo", "up"],
        ];
        for s in &steps {
            ip(s)?; // on failure, drop removes what was made
        }
        Ok(n)
    }

    /// Host a's end of the link up or down.
    pub fn link(&self, up: bool) -> Result<(), String> {
        ip(&["-n", &self.a, "link", "set", &self.va, if up { "up" } else { "down" }])
    }

    /// The command prefix that runs a program in `host`'s namespace ("a" or "b").
    pub fn exec(&self, host: &str) -> [&str; 4] {
        ["ip", "netns", "exec", if host == "a" { &self.a } else { &self.b }]
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.a]); // takes its veth end, and so the pair
        let _ = ip(&["netns", "del", &self.b]);
    }
}
