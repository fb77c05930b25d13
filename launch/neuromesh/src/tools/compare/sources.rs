//! Which schemes a comparison runs, and with which gains: every scheme the
//! launch file and the launch files beside it run on every joint of the
//! same robot and reference, as shipped — none named here, so a new
//! `nm_config::Scheme` in a launch file is compared with no change to this
//! code. PID is the exception: compare tunes it itself (the sweep, `pid.rs`).

use std::path::{Path, PathBuf};

use anyhow::Context;
use nm_config::{Launch, Scheme};

/// One neural (or any non-PID) scheme's row source.
#[derive(Debug, Clone)]
pub(super) struct Source {
    /// The row's name: the scheme's (`dnbc`), or the compared file's
    /// schemes joined by `+` if it mixes them.
    pub scheme: String,
    /// The launch file its gains come from.
    pub path: PathBuf,
    /// The compared launch file with that file's joints.
    pub launch: Launch,
    /// Told of the delay (`delay_known`): a launch file beside it tuned for
    /// one period of delay (`[plant] delay_ticks = 1`, the same scheme on
    /// every joint), if there is one.
    pub delayed: Option<(PathBuf, Launch)>,
}

/// The one scheme every joint runs, if they all run the same.
fn single_scheme(l: &Launch) -> Option<Scheme> {
    let first = l.joint.first()?.scheme;
    l.joint.iter().all(|j| j.scheme == first).then_some(first)
}

/// `launch` with `source`'s joints: scheme, gains, bound and fallback as that file has them.
fn with_joints(launch: &Launch, source: &Launch) -> Launch {
    let mut l = launch.clone();
    l.joint.clone_from(&source.joint);
    for j in &mut l.joint {
        j.host = None;
    }
    l
}

/// The launch files beside `path` (by name, itself left out) for the same
/// robot, reference and number of joints on the simulated plant.
fn siblings(path: &Path, launch: &Launch) -> anyhow::Result<Vec<(PathBuf, Launch)>> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .filter(|p| p.file_name() != path.file_name())
        .collect();
    files.sort();
    Ok(files
        .into_iter()
        .filter_map(|p| nm_runtime::load_launch(&p).ok().map(|l| (p, l)))
        .filter(|(_, other)| {
            other.robot().name == launch.robot().name
                && other.reference == launch.reference
                && other.joint.len() == launch.joint.len()
                && other.plant.backend == nm_config::Backend::Sim
                && other.hosts.is_empty()
        })
        .collect())
}

/// The schemes to compare besides PID, the compared file's own first, then
/// in the order of the files beside it: for each scheme the first file
/// (the compared file itself, then by name) that runs it on every joint on
/// a plant without delay, and the first that does on a plant with one period
/// of it. A compared file that mixes schemes is a row of its own.
pub(super) fn sources(path: &Path, launch: &Launch) -> anyhow::Result<Vec<Source>> {
    let mut files = vec![(path.to_path_buf(), launch.clone())];
    files.extend(siblings(path, launch)?);
    let mut out: Vec<Source> = vec![];
    if single_scheme(launch).is_none() {
        let mut names: Vec<&str> = launch.joint.iter().map(|j| j.scheme.name()).collect();
        names.dedup();
        out.push(Source { scheme: names.join("+"), path: path.into(), launch: launch.clone(), delayed: None });
    }
    for (p, l) in &files {
        let Some(scheme) = single_scheme(l).filter(|s| *s != Scheme::Pid) else { continue };
        if l.plant.delay_ticks == 0 && !out.iter().any(|s| s.scheme == scheme.name()) {
            out.push(Source {
                scheme: scheme.name().into(),
                path: p.clone(),
                launch: with_joints(launch, l),
                delayed: None,
            });
        }
    }
    for s in &mut out {
        s.delayed = files
            .iter()
            .find(|(_, l)| l.plant.delay_ticks == 1 && single_scheme(l).is_some_and(|x| x.name() == s.scheme))
            .map(|(p, l)| (p.clone(), with_joints(launch, l)));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    fn sources(name: &str) -> Vec<super::Source> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch").join(name);
        super::sources(&path, &nm_runtime::load_launch(&path).unwrap()).unwrap()
    }

    fn file(p: &std::path::Path) -> String {
        p.file_name().unwrap().to_string_lossy().into_owned()
    }

    #[test]
    fn the_schemes_come_from_the_launch_files_beside() {
        let two = sources("two_dof.toml");
        let names: Vec<(&str, String)> = two.iter().map(|s| (s.scheme.as_str(), file(&s.path))).collect();
        assert_eq!(names, [("dnbc", "two_dof.toml".into()), ("dnbs", "two_dof_dnbs.toml".into())]);
        assert!(two.iter().all(|s| s.delayed.is_none()));
        let anat = sources("anat_dnbs.toml");
        let names: Vec<(&str, String)> = anat.iter().map(|s| (s.scheme.as_str(), file(&s.path))).collect();
        assert_eq!(names, [("dnbs", "anat_dnbs.toml".into()), ("dnbc", "anat_dnbc.toml".into())]);
        let delayed: Vec<String> = anat.iter().map(|s| file(&s.delayed.as_ref().unwrap().0)).collect();
        assert_eq!(delayed, ["anat_dnbs_delay.toml", "anat_dnbc_delay.toml"]);
        // The gains are the source's, the plant and run the compared file's.
        let dnbc = &anat[1];
        assert_eq!(dnbc.launch.joint[0].scheme, nm_config::Scheme::Dnbc);
        assert!(dnbc.launch.joint[0].dnbc.is_some());
        let mixed = sources("two_dof_mixed.toml");
        assert_eq!(mixed.iter().map(|s| s.scheme.as_str()).collect::<Vec<_>>(), ["dnbc+dnbs", "dnbc", "dnbs"]);
    }
}
