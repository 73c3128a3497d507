//! The default layout and the series' styles: the packing on the left, the
//! series of the whole run stacked on the right, against the `state`
//! timeline.

use rerun::blueprint::VisualizableArchetype as _;
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, SelectionPanel, Spatial2DView, Spatial3DView, TimePanel,
    TimeSeriesView, Vertical,
};
use rerun::components::MarkerShape;

use crate::scene::rgb;

/// The series panels, top to bottom: one `series/<name>` entity each (with
/// its children, the change markers), and its line colour.
pub const SERIES: [(&str, rerun::Color); 6] = [
    ("log10_P", rgb(31, 119, 180)),
    ("phi", rgb(23, 190, 207)),
    ("G", rgb(148, 103, 189)),
    ("B", rgb(140, 86, 75)),
    ("excess_contacts", rgb(188, 189, 34)),
    ("log10_lambda_min", rgb(227, 119, 194)),
];

/// Marker of a point change (recorded cause `CHANGE_CAUSE_CONTINUOUS`):
/// Okabe-Ito bluish green.
pub const POINT_CHANGE: rerun::Color = rgb(0, 158, 115);
/// Marker of every other change (a jump): Okabe-Ito vermillion.
pub const JUMP_CHANGE: rerun::Color = rgb(213, 94, 0);
/// The predicted pressure of the next change.
const PREDICTED: rerun::Color = rgb(120, 120, 120);

/// The series panel of `series/<name>`: its line in `color` with a dot at
/// each accepted state; in the `log10 P` and `N_c - N_c^0` panels the
/// contact changes as markers (point changes green circles, jumps vermillion
/// diamonds) and, for `log10 P`, the predicted pressure of the next change
/// as grey crosses. The styles are the blueprint's (visualizer overrides),
/// not the recording's.
fn series_view(name: &str, color: rerun::Color) -> TimeSeriesView {
    let origin = format!("/series/{name}");
    let mut view = TimeSeriesView::new(name)
        .with_origin(origin.as_str())
        .with_overrides(
            origin.as_str(),
            [
                rerun::SeriesLines::new()
                    .with_colors([color])
                    .with_widths([1.5])
                    .with_names([name])
                    .visualizer(),
                // A dot per accepted state: a run of one state, or a live
                // run's first, shows too (a line needs two).
                rerun::SeriesPoints::new()
                    .with_colors([color])
                    .with_markers([MarkerShape::Circle])
                    .with_marker_sizes([2.0])
                    .with_names([name])
                    .visualizer(),
            ],
        );
    if name == "log10_P" || name == "excess_contacts" {
        for (kind, color, marker) in [
            ("point", POINT_CHANGE, MarkerShape::Circle),
            ("jump", JUMP_CHANGE, MarkerShape::Diamond),
        ] {
            view = view.with_override(
                format!("{origin}/{kind}_change"),
                rerun::SeriesPoints::new()
                    .with_colors([color])
                    .with_markers([marker])
                    .with_marker_sizes([4.0])
                    .with_names([format!("{kind} change")])
                    .visualizer(),
            );
        }
    }
    if name == "log10_P" {
        view = view.with_override(
            format!("{origin}/predicted_event"),
            rerun::SeriesPoints::new()
                .with_colors([PREDICTED])
                .with_markers([MarkerShape::Cross])
                .with_marker_sizes([2.5])
                .with_names(["predicted next change"])
                .visualizer(),
        );
    }
    view
}

/// The layout for a run in `dim` dimensions: the packing on the left, the
/// series stacked on the right; the time panel on the `state` timeline (the
/// `step` timeline keeps every compression step); the selection panel
/// folded away to leave the plots their width.
#[must_use]
pub fn blueprint(dim: usize) -> Blueprint {
    let spatial = if dim == 3 {
        ContainerLike::from(Spatial3DView::new("packing").with_origin("/packing"))
    } else {
        ContainerLike::from(Spatial2DView::new("packing").with_origin("/packing"))
    };
    let series = SERIES.map(|(name, color)| ContainerLike::from(series_view(name, color)));
    Blueprint::new(
        Horizontal::new(vec![spatial, ContainerLike::from(Vertical::new(series))])
            .with_column_shares([3.0, 2.0]),
    )
    .with_auto_views(false)
    .with_time_panel(TimePanel::new().with_timeline("state"))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}
