//! The arguments of `neuromesh run` and what they resolve to: the launch
//! file with the command-line overrides, the mesh's name, this host's share
//! of a mesh across hosts.

use std::path::PathBuf;

use anyhow::bail;
use nm_config::Launch;
use nm_runtime::monotonic_ns;

use crate::mesh::supervise::HostShare;

/// Arguments of `neuromesh run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The launch file (TOML), e.g. launch/two_dof.toml.
    pub launch: PathBuf,
    /// Directory for results.json, run.json, timeseries.csv and the resolved launch file.
    #[arg(long)]
    pub out: PathBuf,
    /// Override the launch file's clock mode.
    #[arg(long, value_parser = ["lockstep", "realtime"])]
    pub clock: Option<String>,
    /// Override the launch file's duration, s; 0 runs until `neuromesh ctl stop` (results are written then).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Override the launch file's control period, s (benchmarks: e.g. 0.0001 for 10 kHz).
    #[arg(long)]
    pub period: Option<f64>,
    /// Tell every controller an `inertia` this many times the launch file's
    /// (the plant is unchanged): how robust a tuning is to a wrong guess.
    #[arg(long, value_name = "FACTOR")]
    pub inertia_scale: Option<f64>,
    /// Mesh name (default: the launch file's name plus a random suffix). Selects the
    /// iceoryx2 prefix, so meshes with different names never see each other.
    #[arg(long)]
    pub mesh: Option<String>,
    /// Of a launch file with `[hosts]`: start this host's share of the mesh
    /// (its controllers and its bridge; docs/distributed.md). Without it, the
    /// gateway's host (`run.host`) starts its share.
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
    /// Record the run for the rerun viewer into this .rrd file (starts the logger).
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Serve the run live: gRPC for `rerun --connect`, and the web viewer (prints the URL).
    #[arg(long)]
    pub serve: bool,
    /// Send the run live to a rerun viewer already running at this URL (rerun+http://host:port/proxy).
    #[arg(long)]
    pub connect: Option<String>,
    /// Start a local rerun viewer (the `rerun` executable on PATH) and show the run in it.
    #[arg(long)]
    pub spawn_viewer: bool,
    /// No logger, whatever the launch file's [viewer] says.
    #[arg(long, conflicts_with_all = ["save", "serve", "connect", "spawn_viewer"])]
    pub no_viewer: bool,
}

/// Read the launch file, apply the command-line overrides, check it all.
pub(super) fn resolve(args: &RunArgs) -> anyhow::Result<Launch> {
    let mut launch = nm_runtime::load_launch(&args.launch)?;
    if let Some(c) = &args.clock {
        launch.run.clock = c.parse().map_err(anyhow::Error::msg)?;
    }
    if let Some(d) = args.duration {
        launch.run.duration = d;
    }
    if let Some(p) = args.period {
        launch.run.period = p;
    }
    if let Some(f) = args.inertia_scale {
        launch.scale_inertia(f).map_err(|e| anyhow::anyhow!("--inertia-scale: {e}"))?;
    }
    let v = &mut launch.viewer;
    if args.no_viewer {
        *v = nm_config::ViewerSection::default();
    }
    if let Some(path) = &args.save {
        let abs = std::env::current_dir().map(|d| d.join(path)).unwrap_or_else(|_| path.clone());
        v.save = Some(abs.display().to_string());
    }
    v.serve |= args.serve;
    v.spawn |= args.spawn_viewer;
    if let Some(url) = &args.connect {
        v.connect = Some(url.clone());
    }
    launch.validate(&format!("{} (with command-line overrides)", args.launch.display()))?;
    Ok(launch)
}

pub(super) fn mesh_name(args: &RunArgs, share: Option<&HostShare>) -> anyhow::Result<String> {
    if let Some(s) = share {
        // Every host of a mesh across hosts derives the same name; this
        // host's own iceoryx2 mesh is named after it too, so two hosts on
        // one machine (the tests) never share a service.
        return Ok(format!("{}-{}", s.key, s.host));
    }
    if let Some(m) = &args.mesh {
        if !ipc_types::names::valid_mesh_name(m) {
            bail!("--mesh {m:?}: use 1-48 characters of A-Z a-z 0-9 _ -");
        }
        return Ok(m.clone());
    }
    let salt = (monotonic_ns() ^ ((std::process::id() as u64) << 20)) & 0xff_ffff;
    Ok(format!("{}-{salt:06x}", launch_stem(args)))
}

/// The launch file's name, as mesh-name characters.
fn launch_stem(args: &RunArgs) -> String {
    let stem = args.launch.file_stem().map_or("mesh".into(), |s| s.to_string_lossy().to_string());
    stem.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-').take(24).collect()
}

/// This launcher's share of a mesh across hosts (None: one host). The
/// mesh's name across hosts is `--mesh`, or the launch file's name: the
/// same on every host without a word between them.
pub(super) fn host_share(args: &RunArgs, launch: &Launch) -> anyhow::Result<Option<HostShare>> {
    let file = args.launch.display();
    let Some(gateway) = launch.gateway_host() else {
        if let Some(h) = &args.host {
            bail!("--host {h}: {file} has no [hosts]; it runs on one host");
        }
        return Ok(None);
    };
    let host = args.host.clone().unwrap_or_else(|| gateway.to_string());
    if !launch.hosts.contains_key(&host) {
        let known: Vec<&str> = launch.hosts.keys().map(String::as_str).collect();
        bail!("--host {host}: {file} has no [hosts.{host}]; its hosts are {}", known.join(", "));
    }
    if host != gateway && launch.joints_on(&host).next().is_none() {
        bail!("--host {host}: no [[joint]] of {file} is placed there (host = {host:?}); nothing to run");
    }
    let key = match &args.mesh {
        Some(m) if ipc_types::names::valid_mesh_name(m) && m.len() <= 40 => m.clone(),
        Some(m) => bail!("--mesh {m:?}: use 1-40 characters of A-Z a-z 0-9 _ - (a mesh across hosts)"),
        None => launch_stem(args),
    };
    Ok(Some(HostShare { gateway: host == gateway, host, key }))
}
