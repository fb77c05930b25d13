//! The mesh runs: the real mesh (`neuromesh run`, each wake-up), the same
//! launch file over Unix-domain sockets (`crate::uds`), and a remote joint
//! over Zenoh, each a variant of a shipped launch file, with the figures
//! read from the run's run.json and results.json.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{bail, Context};

use nm_config::Wakeup;

use super::case::{counted, Case};
use super::knobs::{Knobs, SchedGuard};

/// The per-tick wake-ups the mesh can run with (`run.wakeup`), measured side by side.
pub(super) const WAKEUPS: [Wakeup; 2] = [Wakeup::Event, Wakeup::Futex];

/// A mesh case's `transport`: iceoryx2 for every payload, and its wake-up.
fn transport_of(w: Wakeup) -> &'static str {
    match w {
        Wakeup::Event => "iceoryx2",
        Wakeup::Futex => "iceoryx2-futex",
    }
}

/// "round trip 7 joints" in realtime, "throughput 7 joints" in lockstep.
fn mesh_case_name(n: usize, mode: &str) -> String {
    format!("{} {n} joints", if mode == "lockstep" { "throughput" } else { "round trip" })
}

impl Case {
    /// The figures of a mesh run: its run.json `run` (round trip, ticks/s)
    /// and the worst joint's misses from its results.json in `dir`.
    fn with_run(self, run: &serde_json::Value, dir: &Path) -> anyhow::Result<Self> {
        let rt = &run["round_trip_us"];
        Ok(Case {
            p50_us: rt["p50"].as_f64(),
            p99_us: rt["p99"].as_f64(),
            p999_us: rt["p999"].as_f64(),
            max_us: rt["max"].as_f64(),
            ticks_per_s: run["ticks_per_second"].as_f64(),
            deadline_misses: Some(misses_of(dir)?),
            ..self
        })
    }
}

/// The `neuromesh` executable beside this one: the mesh (`run`) and the
/// one-process bound (`sim`) that the bench measures.
pub(super) fn neuromesh() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the nm-bench executable")?.with_file_name("neuromesh");
    if !exe.exists() {
        bail!("{} is missing: `cargo build --release -p neuromesh`", exe.display());
    }
    Ok(exe)
}

/// One mesh case: which launch file, joints and period, for how long, beside
/// what load, in which clock mode, under which knobs; its output under `out`.
#[derive(Clone, Copy)]
pub(super) struct Setup<'a> {
    pub(super) out: &'a Path,
    pub(super) launch: &'a str,
    pub(super) joints: usize,
    pub(super) period: f64,
    pub(super) secs: f64,
    pub(super) load: &'static str,
    pub(super) mode: &'static str,
    pub(super) knobs: Knobs,
}

impl Setup<'_> {
    /// The case's own directory: `what` (the transport) and its settings.
    fn dir(&self, what: &str) -> PathBuf {
        let k: String = self.knobs.name.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '-' }).collect();
        self.out.join(format!("{what}-{}-{:.0}us-{}-{}-{k}", self.joints, self.period * 1e6, self.mode, self.load))
    }

    /// A case of this setup with no figures yet.
    fn case(&self, transport: &'static str) -> Case {
        let name = mesh_case_name(self.joints, self.mode);
        Case::new(name, transport, self.joints, self.mode, self.period, self.load, self.knobs.name)
    }

    /// The launch file with the case's settings, written into `dir` (robot
    /// inline); `wakeup` overrides `run.wakeup`.
    fn variant(&self, dir: &Path, wakeup: Option<Wakeup>) -> anyhow::Result<(nm_config::Launch, PathBuf)> {
        let mut l = nm_runtime::load_launch(Path::new(self.launch))?;
        l.run.clock =
            if self.mode == "lockstep" { nm_config::ClockMode::Lockstep } else { nm_config::ClockMode::Realtime };
        (l.run.duration, l.run.period) = (self.secs, self.period);
        self.knobs.apply_to(&mut l);
        if let Some(w) = wakeup {
            l.run.wakeup = w;
        }
        l.validate(self.launch)?;
        std::fs::create_dir_all(dir)?;
        let path = dir.join("launch.variant.toml");
        std::fs::write(&path, l.to_toml())?;
        Ok((l, path))
    }
}

fn ticks_of(c: &Case, secs: f64) -> f64 {
    (secs / (c.period_us * 1e-6)).round()
}

pub(super) fn run_json(dir: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(dir.join("run.json")).with_context(|| format!("no run.json in {}", dir.display()))?;
    Ok(serde_json::from_str(&text)?)
}

fn misses_of(dir: &Path) -> anyhow::Result<u64> {
    let text = std::fs::read_to_string(dir.join("results.json"))?;
    let r: serde_json::Value = serde_json::from_str(&text)?;
    Ok(r.as_array().map_or(0, |a| a.iter().map(|j| j["deadline_misses"].as_u64().unwrap_or(0)).max().unwrap_or(0)))
}

/// The real mesh on a launch file, its own process tree, parsed from run.json.
pub(super) fn mesh(s: &Setup, wakeup: Wakeup) -> anyhow::Result<Case> {
    let transport = transport_of(wakeup);
    let dir = s.dir(transport);
    let (_, file) = s.variant(&dir, Some(wakeup))?;
    counted(
        |c| ticks_of(c, s.secs),
        || {
            let o = Command::new(neuromesh()?)
                .args(["run", "--quiet", "--out"])
                .arg(dir.join("run"))
                .arg(&file)
                .output()
                .context("cannot run the mesh")?;
            // A 10 kHz run of gains tuned for 1 ms may track badly; only its timing is read here.
            let run = run_json(&dir.join("run"))?;
            if run["ticks_received"].as_u64().unwrap_or(0) == 0 {
                let (launch, mode, period) = (s.launch, s.mode, s.period);
                bail!("mesh {launch} ({mode}, {period} s) ran no tick: {}", String::from_utf8_lossy(&o.stderr));
            }
            s.case(transport).with_run(&run, &dir.join("run"))
        },
    )
}

/// The same launch file over plain Unix-domain sockets (`crate::uds`).
pub(super) fn uds_mesh(s: &Setup) -> anyhow::Result<Case> {
    let dir = s.dir("uds");
    let (l, file) = s.variant(&dir, None)?;
    counted(
        |c| ticks_of(c, s.secs),
        || {
            // The UDS gateway is this process: it takes the knobs for the case only.
            let _restore = SchedGuard::pin(&s.knobs.cpus())?;
            let (h, tps, misses) = crate::uds::run(&l, &file, &dir.join("sockets"))?;
            Ok(Case { ticks_per_s: Some(tps), deadline_misses: Some(misses), ..s.case("uds").with_latency(&h) })
        },
    )
}

/// A remote joint over Zenoh (docs/distributed.md): launch/two_dof_remote.toml
/// in realtime at its period, joint 2's controller on host b, the two hosts
/// on loopback or (`via = "veth"`) in two network namespaces joined by a veth
/// pair (skipped, saying why, where they cannot be made). The round trip is
/// the whole tick's, as for the local mesh; the bridges' own share is in the
/// run's run.json (`remote_round_trip_us`).
pub(super) fn remote_joint(out: &Path, secs: f64, via: &'static str) -> anyhow::Result<Option<Case>> {
    let ns = match via {
        "veth" => match nm_testkit::netns::Netns::create(5) {
            Ok(n) => Some(n),
            Err(e) => {
                eprintln!("bench: the remote joint over veth needs root and iproute2 ({e}); skipped");
                return Ok(None);
            }
        },
        _ => None,
    };
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let endpoint = format!("tcp/{}:{port}", ns.as_ref().map_or("127.0.0.1", |n| n.addr_a.as_str()));
    let dir = out.join(format!("remote-{via}"));
    std::fs::create_dir_all(&dir)?;
    let mut l = nm_runtime::load_launch(Path::new("launch/two_dof_remote.toml"))?;
    (l.run.clock, l.run.duration) = (nm_config::ClockMode::Realtime, secs);
    for h in l.hosts.values_mut() {
        for e in h.listen.iter_mut().chain(h.connect.iter_mut()) {
            e.clone_from(&endpoint);
        }
    }
    let file = dir.join("launch.variant.toml");
    std::fs::write(&file, l.to_toml())?;
    let key = format!("bench-remote-{}-{via}", std::process::id());
    let command = |host: &str| {
        let mut c = match &ns {
            Some(n) => {
                let [p, rest @ ..] = n.exec(host);
                let mut c = Command::new(p);
                c.args(rest).arg(neuromesh().unwrap_or_default());
                c
            }
            None => Command::new(neuromesh().unwrap_or_default()),
        };
        c.args(["run", "--quiet", "--mesh", &key, "--out"]).arg(dir.join(host)).arg(&file);
        c
    };
    let mut b = command("b").arg("--host").arg("b").stdout(Stdio::null()).spawn().context("cannot start host b")?;
    std::thread::sleep(std::time::Duration::from_secs(1));
    let a = command("a").output().context("cannot run host a")?;
    let _ = b.wait();
    if !a.status.success() {
        bail!("the mesh across hosts ({via}) failed: {}", String::from_utf8_lossy(&a.stderr));
    }
    let run = run_json(&dir.join("a"))?;
    Case::new(
        "round trip 2 joints, joint 2 remote".into(),
        if via == "veth" { "zenoh-veth" } else { "zenoh-loopback" },
        2,
        "realtime",
        l.run.period,
        "idle",
        "default",
    )
    .with_run(&run, &dir.join("a"))
    .map(Some)
}
