//! `neuromesh init`: write a launch file for a robot (a URDF and its tip
//! link, or a robot TOML), ready to run; nm_config::init chooses the
//! figures and says how at the top of the file.

use std::path::{Component, Path, PathBuf};

use anyhow::{bail, Context};

/// Arguments of `neuromesh init`.
#[derive(Debug, Clone, clap::Args)]
pub struct InitArgs {
    /// The robot: a URDF (`.urdf`, with --tip) or a robot TOML, e.g. launch/robots/ur5_robot.urdf
    #[arg(long)]
    pub robot: PathBuf,
    /// A URDF's tip link: the serial chain from the root link to it is the arm (e.g. ee_link)
    #[arg(long)]
    pub tip: Option<String>,
    /// A URDF's first link of the chain (default: the file's root link)
    #[arg(long)]
    pub root: Option<String>,
    /// The scheme every joint runs
    #[arg(long, value_parser = ["dnbc", "dnbs", "pid"])]
    pub scheme: String,
    /// The launch file to write, e.g. launch/ur5.toml (its robot path is written relative to it)
    #[arg(long)]
    pub out: PathBuf,
    /// Control period, s
    #[arg(long, default_value_t = 0.001)]
    pub period: f64,
    /// Overwrite --out if it exists
    #[arg(long)]
    pub force: bool,
}

/// `to` relative to the directory `from` (both made absolute first).
fn relative(from: &Path, to: &Path) -> anyhow::Result<PathBuf> {
    let abs = |p: &Path| p.canonicalize().with_context(|| format!("cannot find {}", p.display()));
    let (from, to) = (abs(from)?, abs(to)?);
    let (a, b): (Vec<Component>, Vec<Component>) = (from.components().collect(), to.components().collect());
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..a.len() {
        out.push("..");
    }
    for c in &b[common..] {
        out.push(c);
    }
    Ok(out)
}

pub fn init(a: &InitArgs) -> anyhow::Result<()> {
    if a.out.exists() && !a.force {
        bail!("{} exists: give --force to overwrite it", a.out.display());
    }
    let dir = a.out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!("{}: no such directory for --out", dir.display());
    }
    let robot_path = relative(dir, &a.robot)?;
    let robot_rel = robot_path.to_str().context("the robot's path is not UTF-8")?.to_string();
    let is_urdf = robot_rel.ends_with(".urdf");
    if is_urdf != a.tip.is_some() {
        bail!(
            "{}: {}",
            a.robot.display(),
            if is_urdf { "a URDF needs --tip LINK (the chain's last link)" } else { "--tip is for a URDF only" }
        );
    }
    let load = |rel: &str| -> Result<(String, String), nm_config::RobotReadError> {
        let p = dir.join(rel);
        let shown = p.display().to_string();
        std::fs::read_to_string(&p)
            .map(|t| (t, shown.clone()))
            .map_err(|error| nm_config::RobotReadError { file: shown, error })
    };
    let chain = nm_config::urdf::ChainSpec {
        tip: a.tip.clone().unwrap_or_default(),
        root: a.root.clone(),
        locked: Default::default(),
    };
    let robot = nm_config::load_robot_file(&robot_rel, &chain, &load)?;
    let scheme = match a.scheme.as_str() {
        "dnbc" => nm_config::Scheme::Dnbc,
        "dnbs" => nm_config::Scheme::Dnbs,
        _ => nm_config::Scheme::Pid,
    };
    let spec = nm_config::init::InitSpec {
        robot_path: robot_rel,
        tip: a.tip.clone(),
        root: a.root.clone(),
        scheme,
        period: a.period,
    };
    let text =
        nm_config::init::launch_text(&robot, &spec).map_err(|e| anyhow::anyhow!("{}: {e}", a.robot.display()))?;
    // What it wrote must load as any launch file does.
    nm_config::Launch::parse(&text, &a.out.display().to_string(), &load)
        .with_context(|| "the launch file made does not load (a bug in neuromesh init)")?;
    std::fs::write(&a.out, &text).with_context(|| format!("cannot write {}", a.out.display()))?;
    println!("{}: {} joints of {} under {}; run it with", a.out.display(), robot.joints(), robot.name, a.scheme);
    println!("  neuromesh run {} --out results/{}_{}", a.out.display(), robot.name, a.scheme);
    Ok(())
}
