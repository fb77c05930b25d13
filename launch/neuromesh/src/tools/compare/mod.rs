//! `neuromesh compare`: a launch file's robot and reference under every
//! scheme the launch files beside it run (`sources.rs`) and a PID tuned by
//! compare itself (`pid.rs`), under every condition a real arm adds
//! (`conditions.rs`: nominal, one period of delay untold and told, motor
//! lag, encoder noise, friction, torque ripple, a payload, the inertia
//! guessed ×2, and all of a real arm's at once). The PID twice: tuned once
//! on the nominal plant and held (`pid`, what a user who tuned on the bench
//! gets on the real arm), and re-tuned under each condition
//! (`pid_retuned`, its best case). Each run in this process on every core
//! (`runner.rs`); one table, compare.json, compare.md, compare.png
//! (`report.rs`), and every run's own results under `runs/` (docs/pid.md).

mod conditions;
mod pid;
mod report;
mod runner;
mod sources;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use nm_config::Launch;

use conditions::CONDITIONS;
use pid::{Pid, Point, Swept};
use report::{Comparison, Row, SchemeSource};
use runner::{cores, par_map, Outcome, Runner};

/// Arguments of `neuromesh compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareArgs {
    /// The launch file whose robot, reference and plant are compared
    /// (simulated plants only). Every scheme it or a launch file beside it
    /// (same robot and reference) runs on every joint is compared, with
    /// that file's gains; PID is tuned by compare.
    pub launch: PathBuf,
    /// Directory for compare.json, compare.md, compare.png and runs/ (default: compare/<launch name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the launch file's duration, s (a quick look; the figures then compare less).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Runs at once (default: the cores this process may use).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// A TrueType font for the figure's labels (default: the built-in DejaVu Sans).
    #[arg(long)]
    pub font: Option<PathBuf>,
}

/// Work for the threads after the nominal PID sweep.
enum Job {
    /// One run of a scheme as shipped under a condition.
    Single { launch: Box<Launch>, dir: PathBuf },
    /// The PID under a condition: tuned once (the nominal sweep's
    /// bandwidths), then re-tuned by a sweep started from there.
    Pid { cond: &'static str },
}

enum Done {
    Single(Outcome),
    Pid(Point, Swept),
}

/// A row's run: made by job `job`, or the same launch file as an earlier row's.
struct Planned {
    scheme: String,
    cond: &'static str,
    gains_from: String,
    job: usize,
}

fn rel(out: &Path, dir: &Path) -> String {
    dir.strip_prefix(out).unwrap_or(dir).display().to_string()
}

pub fn compare(args: &CompareArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut launch = nm_runtime::load_launch(&args.launch)?;
    if let Some(d) = args.duration {
        launch.run.duration = d;
    }
    launch.validate(&args.launch.display().to_string())?;
    anyhow::ensure!(
        launch.plant.backend == nm_config::Backend::Sim,
        "{}: compare runs the simulated plant only (this file drives another plant)",
        args.launch.display()
    );
    let stem = args.launch.file_stem().map_or("launch".into(), |s| s.to_string_lossy().into_owned());
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("compare").join(&stem));
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir).with_context(|| format!("cannot create {}", runs_dir.display()))?;
    let threads = args.jobs.unwrap_or_else(cores).max(1);
    let sources = sources::sources(&args.launch, &launch)?;
    for s in &sources {
        eprintln!("neuromesh compare: {} with the gains of {}", s.scheme, s.path.display());
    }
    let pid = Pid::new(&launch)?;
    let runner = Runner::default();

    // The PID tuned on the nominal plant: the bench tuning every `pid` row holds.
    let nominal = pid::sweep(
        &runner,
        &pid,
        "nominal",
        None,
        &runs_dir.join("pid-nominal-sweep"),
        &runs_dir.join("pid-nominal"),
        threads,
    )?;
    let tuned = nominal.best.idx.clone();
    let wn: Vec<String> = pid.wn(&tuned).iter().map(|w| format!("{w:.0}")).collect();
    eprintln!("neuromesh compare: PID tuned on the nominal plant: wn {} rad/s ({} runs)", wn.join("/"), nominal.runs);

    // Every other run, planned first so that a condition which leaves a
    // row's launch file as another condition had it (PID under delay_known
    // is PID under delay) reuses that run instead of repeating it.
    let mut jobs: Vec<Job> = vec![];
    let mut keys: Vec<(String, Launch)> = vec![];
    let mut planned: Vec<Planned> = vec![];
    let mut pid_jobs: Vec<(&str, usize)> = vec![];
    for cond in CONDITIONS.iter().map(|c| c.name) {
        for s in &sources {
            let (path, l) = match &s.delayed {
                Some((p, d)) if cond == "delay_known" => (p, d),
                _ => (&s.path, &s.launch),
            };
            let l = conditions::apply(l, cond)?;
            let job = match keys.iter().position(|(k, x)| *k == s.scheme && *x == l) {
                Some(i) => i,
                None => {
                    keys.push((s.scheme.clone(), l.clone()));
                    jobs.push(Job::Single { launch: Box::new(l), dir: runs_dir.join(format!("{}-{cond}", s.scheme)) });
                    jobs.len() - 1
                }
            };
            planned.push(Planned { scheme: s.scheme.clone(), cond, gains_from: path.display().to_string(), job });
        }
        if cond != "nominal" {
            let l = pid.at(&tuned, cond)?;
            let job = match keys.iter().position(|(k, x)| k == "pid" && *x == l) {
                Some(i) => i,
                None => {
                    keys.push(("pid".into(), l));
                    jobs.push(Job::Pid { cond });
                    jobs.len() - 1
                }
            };
            pid_jobs.push((cond, job));
        }
    }
    // The sweeps are the long jobs: they go first.
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by_key(|&i| !matches!(jobs[i], Job::Pid { .. }));
    let done = par_map(threads, &order, |&i| match &jobs[i] {
        Job::Single { launch, dir } => Ok(Done::Single(runner.run(launch, dir))),
        Job::Pid { cond } => {
            let once_dir = runs_dir.join(format!("pid-{cond}"));
            let once = Point::kept(tuned.clone(), runner.run(&pid.at(&tuned, cond)?, &once_dir), once_dir);
            let swept = pid::sweep(
                &runner,
                &pid,
                cond,
                Some(once.clone()),
                &runs_dir.join(format!("pid_retuned-{cond}-sweep")),
                &runs_dir.join(format!("pid_retuned-{cond}")),
                1,
            )?;
            eprintln!("neuromesh compare: {cond} done ({} runs to re-tune the PID)", swept.runs + 1);
            Ok(Done::Pid(once, swept))
        }
    })?;
    let mut results: Vec<Option<Done>> = (0..jobs.len()).map(|_| None).collect();
    for (i, d) in order.into_iter().zip(done) {
        results[i] = Some(d);
    }
    let result = |i: usize| results[i].as_ref().expect("every job ran");

    let pid_row = |scheme: &str, cond: &str, p: &Point, gains_from: String, runs: Option<usize>| {
        let mut r = Row::new(scheme, cond, gains_from, rel(&out, &p.dir), &p.out);
        r.bandwidth = Some(pid.wn(&p.idx));
        r.sweep_runs = runs;
        r
    };
    let once_from = "tuned once: the sweep on the nominal plant, held".to_string();
    let mut rows = vec![];
    for cond in CONDITIONS.iter().map(|c| c.name) {
        for p in planned.iter().filter(|p| p.cond == cond) {
            let Done::Single(outcome) = result(p.job) else { unreachable!("a scheme's run is a single run") };
            let Job::Single { dir, .. } = &jobs[p.job] else { unreachable!() };
            rows.push(Row::new(&p.scheme, cond, p.gains_from.clone(), rel(&out, dir), outcome));
        }
        let (once, swept) = match pid_jobs.iter().find(|(c, _)| *c == cond) {
            None => (&nominal.best, &nominal),
            Some((_, job)) => match result(*job) {
                Done::Pid(once, swept) => (once, swept),
                Done::Single(_) => unreachable!("a PID job is a sweep"),
            },
        };
        let retuned = if swept.found {
            "re-tuned: the sweep under this condition".to_string()
        } else {
            "re-tuned: the sweep under this condition found no bandwidth inside the effort rule (the lowest swept)"
                .to_string()
        };
        rows.push(pid_row("pid", cond, once, once_from.clone(), None));
        rows.push(pid_row(
            "pid_retuned",
            cond,
            &swept.best,
            retuned,
            Some(swept.runs + usize::from(cond != "nominal")),
        ));
    }
    report::against_nominal(&mut rows);

    let c = Comparison {
        launch: args.launch.display().to_string(),
        robot: launch.robot().name.clone(),
        duration: launch.run.duration,
        period: launch.run.period,
        conditions: CONDITIONS.to_vec(),
        schemes: sources
            .iter()
            .map(|s| SchemeSource {
                scheme: s.scheme.clone(),
                gains_from: s.path.display().to_string(),
                delay_known_gains_from: s.delayed.as_ref().map(|(p, _)| p.display().to_string()),
            })
            .collect(),
        pid_sweep: "wn per joint on 200·√2^i rad/s (i ≥ −11, wn T ≤ 0.75), damping 1, kp = m wn², kd = 2 m wn, \
                    ki = m wn³/10 on each joint's rough inertia; the lowest geometric-mean MSE over the joints among \
                    the bandwidths inside the effort rule on every joint, found coarse to fine (one wn for all joints \
                    on every other grid point, then coordinate descent over the joints a grid step at a time); pid: \
                    swept on the nominal plant and held, pid_retuned: swept under each condition from there"
            .to_string(),
        pid_grid: pid.grid.clone(),
        runs: runner.runs().0,
        runs_stopped: runner.runs().1,
        seconds: started.elapsed().as_secs_f64(),
        rows,
    };
    report::print_table(&c);
    let json = out.join("compare.json");
    std::fs::write(&json, serde_json::to_string_pretty(&c)? + "\n")
        .with_context(|| format!("cannot write {}", json.display()))?;
    let md = out.join("compare.md");
    std::fs::write(&md, report::markdown(&c)).with_context(|| format!("cannot write {}", md.display()))?;
    let png = out.join("compare.png");
    super::plot::load_font(args.font.as_deref())?;
    report::draw(&png, &c)?;
    println!(
        "compare: {} runs ({} stopped before their end, {} threads) in {:.0} s; {}, {} and {}",
        c.runs,
        c.runs_stopped,
        threads,
        c.seconds,
        json.display(),
        md.display(),
        png.display()
    );
    Ok(())
}
