//! The default blueprint: the viewer's layout, sent to every sink (the
//! recording too, so `rerun run.rrd` opens with the same layout as a live run).
//!
//! Made for the two questions a user asks (issue 17):
//! * "is every joint tracking?" — an **overview** tab: every joint's tracking
//!   error in one plot (one colour per joint), every joint's torque as a
//!   fraction of its limit in another, the 3D arm and the event log;
//! * "what is this joint doing?" — **one tab per joint**: position vs
//!   reference vs identifier, the errors, the torque against its limits and
//!   the EKF health, in a 2×2 grid.
//!
//! No legend covers the data: every view's legend is hidden and its title
//! names the series and their colours (hovering a curve names it too).
//!
//! The Rust blueprint API (0.36) has no setter for a time series' legend
//! (`PlotLegend`, a view property); [`send`] adds it to the blueprint's own
//! store (at `view/<id>/PlotLegend`, as the Python API does) before the
//! activation command.

use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Grid, Horizontal, SelectionPanel, Spatial3DView,
    Tabs, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes::PlotLegend;
use rerun::external::re_sdk_types::blueprint::components::PanelState;
use rerun::log::LogMsg;
use rerun::{EntityPath, RecordingStream, StoreKind};

/// One colour per joint (matplotlib's tab10), with its name for the view titles.
const JOINT_COLORS: [(&str, [u8; 3]); 10] = [
    ("blue", [31, 119, 180]),
    ("orange", [255, 127, 14]),
    ("green", [44, 160, 44]),
    ("red", [214, 39, 40]),
    ("purple", [148, 103, 189]),
    ("brown", [140, 86, 75]),
    ("pink", [227, 119, 194]),
    ("grey", [127, 127, 127]),
    ("olive", [188, 189, 34]),
    ("cyan", [23, 190, 207]),
];

/// Joint `j`'s (1-based) colour and its name.
fn joint_entry(j: usize) -> (&'static str, [u8; 3]) {
    JOINT_COLORS[(j - 1) % JOINT_COLORS.len()]
}

/// "joint 1 blue, 2 orange, …": the overview's colour key, in its titles.
fn color_key(n: usize) -> String {
    let key: Vec<String> = (1..=n).map(|j| format!("{j} {}", joint_entry(j).0)).collect();
    format!("joint {}", key.join(", "))
}

/// Joint `j`'s (1-based) colour in the overview.
pub fn joint_color(j: usize) -> rerun::Color {
    let [r, g, b] = joint_entry(j).1;
    rerun::Color::from_rgb(r, g, b)
}

/// A time series view as a layout item; its blueprint path goes in `no_legend` for [`send`].
fn without_legend(view: TimeSeriesView, no_legend: &mut Vec<EntityPath>) -> ContainerLike {
    let like: ContainerLike = view.into();
    if let ContainerLike::View(v) = &like {
        no_legend.push(v.blueprint_path());
    }
    like
}

/// Series lines that show only the first of an entity's series, all named `name`, in `color`.
fn first_series_as(name: String, color: rerun::Color, others: usize) -> rerun::blueprint::Visualizer {
    use rerun::blueprint::VisualizableArchetype as _;
    let hidden = std::iter::repeat_n(false, others);
    rerun::SeriesLines::new()
        .with_names(std::iter::repeat_n(name, others + 1))
        .with_colors(std::iter::repeat_n(color, others + 1))
        .with_visible_series(std::iter::once(true).chain(hidden))
        .visualizer()
}

/// The overview: all joints' tracking errors, all torques over their limits, the arm, the events.
fn overview(n: usize, no_legend: &mut Vec<EntityPath>) -> ContainerLike {
    let mut errors = TimeSeriesView::new(format!("tracking error (rad): {}", color_key(n)))
        .with_contents((1..=n).map(|j| format!("/joints/{j}/error")));
    for j in 1..=n {
        errors = errors
            .with_override(format!("/joints/{j}/error"), first_series_as(format!("joint {j}"), joint_color(j), 1));
    }
    let effort = TimeSeriesView::new(format!("torque / limit (±1: saturated): {}", color_key(n)))
        .with_contents((1..=n).map(|j| format!("/joints/{j}/effort")));
    let plots = Vertical::new([without_legend(errors, no_legend), without_legend(effort, no_legend)]);
    let side = Vertical::new([
        Spatial3DView::new("arm").with_origin("/arm").into(),
        TextLogView::new("events").with_origin("/events").into(),
    ])
    .with_row_shares([3.0, 2.0]);
    Horizontal::new([plots.into(), side.into()]).with_column_shares([2.0, 1.0]).with_name("overview").into()
}

/// Joint `j`'s tab: position, errors, torque, EKF health (and the motor
/// current where the plant measures it); names in the titles, no legends.
fn joint(j: usize, currents: bool, no_legend: &mut Vec<EntityPath>) -> ContainerLike {
    let mut views = vec![
        ("position", "position (rad): reference grey, measured blue, identifier orange"),
        ("error", "error (rad): tracking red, identification purple, sliding surface brown"),
        ("torque", "torque (N·m): applied green, ±limit thin grey"),
        ("ekf", "EKF health: trace P cyan, weight norm olive"),
    ];
    if currents {
        views.push(("current", "motor current (A), measured by its card"));
    }
    let views: Vec<ContainerLike> = views
        .into_iter()
        .map(|(what, title)| {
            let view = TimeSeriesView::new(format!("joint {j} {title}")).with_origin(format!("/joints/{j}/{what}"));
            without_legend(view, no_legend)
        })
        .collect();
    Grid::new(views).with_grid_columns(2).with_name(format!("joint {j}")).into()
}

/// The layout, and the views whose legend to hide.
fn layout(n: usize, currents: bool) -> (Blueprint, Vec<EntityPath>) {
    let mut no_legend = Vec::new();
    let tabs: Vec<ContainerLike> = std::iter::once(overview(n, &mut no_legend))
        .chain((1..=n).map(|j| joint(j, currents, &mut no_legend)))
        .collect();
    let blueprint = Blueprint::new(Tabs::new(tabs))
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_state(PanelState::Collapsed));
    (blueprint, no_legend)
}

/// Send the default layout of an `n`-joint mesh to `rec` (made active and default).
///
/// The blueprint is first rendered into a memory stream, then the legends
/// are appended to the same blueprint store, then everything is sent with
/// the activation command, so a viewer never shows a half-made layout.
pub fn send(rec: &RecordingStream, n: usize, currents: bool) -> anyhow::Result<()> {
    let (blueprint, no_legend) = layout(n, currents);
    let (scratch, storage) = rerun::RecordingStreamBuilder::new("neuromesh").memory()?;
    blueprint.send(&scratch, BlueprintActivation { make_active: true, make_default: true })?;
    let (mut msgs, mut activation) = (Vec::new(), None::<BlueprintActivationCommand>);
    for msg in storage.take() {
        match msg {
            LogMsg::BlueprintActivationCommand(cmd) => activation = Some(cmd),
            m if m.store_id().kind() == StoreKind::Blueprint => msgs.push(m),
            _ => {}
        }
    }
    let activation = activation.ok_or_else(|| anyhow::anyhow!("the blueprint has no activation command"))?;
    let (props, props_storage) = rerun::RecordingStreamBuilder::new(activation.blueprint_id.application_id().clone())
        .recording_id(activation.blueprint_id.recording_id().clone())
        .blueprint()
        .memory()?;
    props.set_time_sequence("blueprint", 0);
    for view in &no_legend {
        props.log(view.join(&EntityPath::from_single_string("PlotLegend")), &PlotLegend::new().with_visible(false))?;
    }
    msgs.extend(props_storage.take().into_iter().filter(|m| matches!(m, LogMsg::ArrowMsg(..))));
    rec.send_blueprint(msgs, activation);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_colour_key_names_every_joint_in_its_colour() {
        assert_eq!(color_key(3), "joint 1 blue, 2 orange, 3 green");
        assert_eq!(joint_color(11), joint_color(1), "the palette wraps after 10 joints");
    }

    #[test]
    fn every_time_series_view_has_its_legend_hidden() {
        for (n, currents) in [(1, false), (2, false), (7, false), (5, true)] {
            let (_, no_legend) = layout(n, currents);
            let per_joint = if currents { 5 } else { 4 };
            assert_eq!(no_legend.len(), 2 + per_joint * n, "{n} joints: 2 overview plots and {per_joint} per joint");
            let unique: std::collections::HashSet<_> = no_legend.iter().collect();
            assert_eq!(unique.len(), no_legend.len(), "{n} joints: one view each");
        }
    }
}
