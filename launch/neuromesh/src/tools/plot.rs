//! `neuromesh plot`: a run's results as PNG figures for reports, no viewer
//! needed — per joint, like the dissertation's figures: tracking (position
//! against the reference, and the identifier's estimate where the scheme has
//! one, as Figs 5.7 and 5.13–5.17), the tracking and identification errors,
//! the torque against its limits, and the motor current where the plant
//! measures it (the serial ANAT), stacked on one time axis.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use plotters::prelude::*;

/// Arguments of `neuromesh plot`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// A run's output directory (with timeseries.csv and results.json).
    pub run: PathBuf,
    /// Where to write the PNGs (default: <run>/figures).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A TrueType font for the labels (default: the built-in DejaVu Sans).
    #[arg(long)]
    pub font: Option<PathBuf>,
    /// Image size, pixels.
    #[arg(long, default_value_t = 1200)]
    pub width: u32,
    #[arg(long, default_value_t = 900)]
    pub height: u32,
}

/// The labels' font, carried in the binary (DejaVu Sans; its licence is
/// `launch/neuromesh/assets/DejaVuSans-LICENSE.txt`), so the figures need no
/// font installed on the machine.
const BUILT_IN_FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Register the labels' font: `given` (a TrueType file) or the built-in one.
pub(crate) fn load_font(given: Option<&Path>) -> anyhow::Result<()> {
    let (bytes, what): (&'static [u8], String) = match given {
        Some(p) => {
            let bytes = std::fs::read(p).with_context(|| format!("cannot read the font {}", p.display()))?;
            (Box::leak(bytes.into_boxed_slice()), p.display().to_string())
        }
        None => (BUILT_IN_FONT, "the built-in DejaVu Sans".to_string()),
    };
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow::anyhow!("{what} is not a usable TrueType font"))
}

/// One joint's columns of timeseries.csv.
struct Joint {
    q: Vec<f64>,
    qd: Vec<f64>,
    chi: Vec<f64>,
    u: Vec<f64>,
    current: Vec<f64>,
}

/// timeseries.csv: time and per joint q, qd, chi, u, mode (and i, the current, where measured).
fn read_series(path: &Path) -> anyhow::Result<(Vec<f64>, Vec<Joint>)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().context("empty timeseries.csv")?.split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let n = (1..).take_while(|j| col(&format!("q{j}")).is_some()).count();
    if header.first() != Some(&"t") || n == 0 {
        bail!("{}: not a neuromesh timeseries (header {header:?})", path.display());
    }
    let idx: Vec<[usize; 5]> =
        (1..=n).map(|j| ["q", "qd", "chi", "u", "i"].map(|c| col(&format!("{c}{j}")).unwrap_or(usize::MAX))).collect();
    let empty = || Joint { q: vec![], qd: vec![], chi: vec![], u: vec![], current: vec![] };
    let (mut t, mut joints) = (Vec::new(), (0..n).map(|_| empty()).collect::<Vec<_>>());
    for (k, line) in lines.enumerate() {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
        let get = |i: usize| v.get(i).copied().unwrap_or(f64::NAN);
        if v.len() != header.len() {
            bail!("{}: line {} has {} fields, the header {}", path.display(), k + 2, v.len(), header.len());
        }
        t.push(v[0]);
        for (j, [iq, iqd, ichi, iu, ii]) in idx.iter().enumerate() {
            joints[j].q.push(get(*iq));
            joints[j].qd.push(get(*iqd));
            joints[j].chi.push(get(*ichi));
            joints[j].u.push(get(*iu));
            joints[j].current.push(get(*ii));
        }
    }
    Ok((t, joints))
}

/// The finite range of some series, widened a little (never empty).
fn range<'a>(series: impl IntoIterator<Item = &'a [f64]>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &v in s.iter().filter(|v| v.is_finite()) {
            (lo, hi) = (lo.min(v), hi.max(v));
        }
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

type Panel<'a> = (&'a str, &'a str, Vec<(&'a str, &'a [f64], RGBColor)>);

fn draw(path: &Path, title: &str, t: &[f64], panels: &[Panel], size: (u32, u32)) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 28))?;
    let areas = root.split_evenly((panels.len(), 1));
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-9);
    for (area, (name, unit, lines)) in areas.iter().zip(panels) {
        let (lo, hi) = range(lines.iter().map(|(_, s, _)| *s));
        let mut chart = ChartBuilder::on(area)
            .caption(*name, ("sans-serif", 20))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..t_end, lo..hi)?;
        chart.configure_mesh().x_desc("t (s)").y_desc(*unit).label_style(("sans-serif", 14)).draw()?;
        for (label, s, color) in lines {
            let c = *color;
            chart
                .draw_series(LineSeries::new(
                    t.iter().zip(s.iter()).filter(|(_, v)| v.is_finite()).map(|(&a, &b)| (a, b)),
                    c.stroke_width(2),
                ))?
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
    }
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

pub fn plot(args: &PlotArgs) -> anyhow::Result<()> {
    load_font(args.font.as_deref())?;
    let (t, joints) = read_series(&args.run.join("timeseries.csv"))?;
    let results: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(args.run.join("results.json"))
            .with_context(|| format!("no results.json in {}", args.run.display()))?,
    )?;
    let out = args.out.clone().unwrap_or_else(|| args.run.join("figures"));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    for (j, s) in joints.iter().enumerate() {
        let r = &results[j];
        let limit = r["torque_limit"].as_f64().unwrap_or(f64::NAN);
        let (scheme, mse) = (r["scheme"].as_str().unwrap_or("?").to_uppercase(), r["mse"].as_f64().unwrap_or(f64::NAN));
        let error: Vec<f64> = s.q.iter().zip(&s.qd).map(|(a, b)| a - b).collect();
        let ident: Vec<f64> = s.q.iter().zip(&s.chi).map(|(a, b)| a - b).collect();
        let (plus, minus) = (vec![limit; t.len()], vec![-limit; t.len()]);
        let has = |v: &[f64]| v.iter().any(|x| x.is_finite());
        let mut tracking =
            vec![("reference", &s.qd[..], RGBColor(140, 140, 140)), ("joint", &s.q[..], RGBColor(31, 119, 180))];
        let mut errors = vec![("q - q_ref", &error[..], RGBColor(214, 39, 40))];
        if has(&s.chi) {
            tracking.push(("identifier chi1", &s.chi[..], RGBColor(255, 127, 14)));
            errors.push(("q - chi1 (identification)", &ident[..], RGBColor(148, 103, 189)));
        }
        let mut panels: Vec<Panel> = vec![
            ("tracking", "q (rad or m)", tracking),
            ("errors", "rad or m", errors),
            (
                "torque",
                "u (N m or N)",
                vec![
                    ("applied", &s.u[..], RGBColor(44, 160, 44)),
                    ("+limit", &plus[..], RGBColor(120, 120, 120)),
                    ("-limit", &minus[..], RGBColor(120, 120, 120)),
                ],
            ),
        ];
        if has(&s.current) {
            panels.push((
                "motor current (measured by the card)",
                "i (A)",
                vec![("current", &s.current[..], RGBColor(23, 190, 207))],
            ));
        }
        let path = out.join(format!("joint{}.png", j + 1));
        let title = format!("joint {} ({scheme}), MSE {mse:.3e}", j + 1);
        draw(&path, &title, &t, &panels, (args.width, args.height))?;
        println!("{}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use plotters::prelude::*;

    #[test]
    fn the_built_in_font_draws_labels_with_no_font_file_on_the_machine() {
        super::load_font(None).expect("the built-in font registers");
        let (w, h) = (200u32, 40u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            root.draw_text("joint 1", &("sans-serif", 20).into_font().color(&BLACK), (5, 5)).expect("text drawn");
            root.present().unwrap();
        }
        let inked = buf.chunks(3).filter(|p| p[0] < 128).count();
        assert!(inked > 50, "the label left {inked} dark pixels: no glyphs drawn");
    }
}
