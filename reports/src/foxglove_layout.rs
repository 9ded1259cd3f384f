//! `foxglove-layout.json`: a Foxglove layout for the recording a report is for — the robot in a 3D
//! panel with its frames and the wrench as an arrow at the TCP, plots of the force and the TCP per
//! axis, the trial events and the recorder's counters.
//!
//! The format is the one the Foxglove app writes with Layouts → Export and reads with Layouts →
//! Import from file: panels by id (`Kind!name`) in `configById`, arranged by the binary split tree in
//! `layout`. Foxglove publishes no schema for it; every key here is one a layout exported by a recent
//! Foxglove uses for that panel kind, or one of its SDK's typed layout model (the test fixture
//! `tests/fixtures/foxglove/exported-keys.json` lists them, with where they were found).
//!
//! The 3D panel has no display of `geometry_msgs/msg/WrenchStamped`, so the layout carries a user
//! script that turns each wrench into an arrow (a `foxglove.SceneUpdate`) in the wrench's own
//! `header.frame_id` (the base frame), starting at the tracker's last TCP position, which the 3D
//! panel shows. No `followTf` is set: Foxglove then displays in
//! `base_link` when the transforms have it, else in the root of the transform tree — the robot's
//! base either way.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ReportError, Result};

/// The file name of the layout, beside `report.html`.
pub const FILE_NAME: &str = "foxglove-layout.json";

/// The topic of the robot's URDF (`std_msgs/msg/String`), as robot_state_publisher names it.
pub const ROBOT_DESCRIPTION_TOPIC: &str = "/robot_description";
/// The link frames' transforms (`tf2_msgs/msg/TFMessage`).
pub const TF_TOPIC: &str = "/tf";
/// The fixed joints' transforms.
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// The model's TCP frame.
pub const TCP_FRAME: &str = "tcp";
/// The tracker's measured TCP frame.
pub const TCP_MEASURED_FRAME: &str = "tcp_measured";
/// Where the user script publishes the wrench's arrow (Foxglove's prefix for script outputs).
pub const WRENCH_ARROW_TOPIC: &str = "/foxglove_script/wrench_arrow";

/// Arrow length per newton of force (m/N): 20 N, a typical load, is 20 cm.
const ARROW_M_PER_N: f64 = 0.01;

/// The topics of the recording a layout is for, each role's as the analysis found it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RecordingTopics {
    /// The recording.
    pub file: String,
    /// `geometry_msgs/msg/WrenchStamped`.
    pub wrench: String,
    /// `geometry_msgs/msg/PoseStamped`, if the recording has it.
    pub tcp_pose: Option<String>,
    /// `geometry_msgs/msg/Vector3Stamped`, if the recording has it.
    pub tcp_displacement: Option<String>,
    /// `nullstiff_msgs/msg/TrialEvent`, if the recording has it.
    pub events: Option<String>,
    /// `nullstiff_msgs/msg/RecorderStats`, if the recording has it.
    pub recorder_stats: Option<String>,
}

/// A Foxglove layout, as the app exports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct FoxgloveLayout {
    /// Each panel's configuration by its id, `Kind!name`.
    pub config_by_id: BTreeMap<String, PanelConfig>,
    /// None are set.
    pub global_variables: GlobalVariables,
    /// User scripts by id.
    pub user_nodes: BTreeMap<String, UserScript>,
    /// Playback.
    pub playback_config: PlaybackConfig,
    /// How the panels are arranged.
    pub layout: LayoutNode,
}

/// The layout's global variables: none.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlobalVariables {}

/// Playback settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaybackConfig {
    /// Playback speed (1 is real time).
    pub speed: f64,
}

/// A user script: TypeScript that Foxglove runs on its input topics, publishing on its output topic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct UserScript {
    /// Shown in the script editor.
    pub name: String,
    /// The script.
    pub source_code: String,
}

/// A node of the arrangement: a panel by id, or two nodes side by side or one above the other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum LayoutNode {
    /// A panel's id.
    Panel(String),
    /// Two nodes.
    Split(Box<Split>),
}

/// Two nodes of the arrangement and how the space is shared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct Split {
    /// Left or top.
    pub first: LayoutNode,
    /// Right or bottom.
    pub second: LayoutNode,
    /// `row`: side by side; `column`: one above the other.
    pub direction: Direction,
    /// The first node's share (%).
    pub split_percentage: f64,
}

/// How a split places its nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub enum Direction {
    /// Side by side.
    Row,
    /// One above the other.
    Column,
}

/// One panel's configuration. Each kind's keys are disjoint from the others' (a 3D panel has
/// `cameraState`, a plot `paths`, a raw message view `topicPath`), so the kind is told by its keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PanelConfig {
    /// A 3D panel.
    ThreeDee(Box<ThreeDeeConfig>),
    /// A plot.
    Plot(PlotConfig),
    /// A raw message view.
    RawMessages(RawMessagesConfig),
}

impl PanelConfig {
    /// The panel kind, the part of a panel id before `!`.
    pub fn kind(&self) -> &'static str {
        match self {
            PanelConfig::ThreeDee(_) => "3D",
            PanelConfig::Plot(_) => "Plot",
            PanelConfig::RawMessages(_) => "RawMessages",
        }
    }
}

/// A 3D panel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct ThreeDeeConfig {
    /// Where the camera looks from.
    pub camera_state: CameraState,
    /// Whether the camera follows the display frame: `follow-none` keeps it still.
    pub follow_mode: String,
    /// Scene settings.
    pub scene: Scene,
    /// Per-frame settings, by `frame:<frame id>`.
    pub transforms: BTreeMap<String, Visibility>,
    /// Per-topic settings, by topic name.
    pub topics: BTreeMap<String, Visibility>,
    /// Custom layers by id: the grid.
    pub layers: BTreeMap<String, GridLayer>,
}

/// The 3D panel's camera (angles in degrees, distances in m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct CameraState {
    /// Distance from the target (m).
    pub distance: f64,
    /// 3D (`true`) or a top view.
    pub perspective: bool,
    /// Polar angle from the display frame's z axis (°).
    pub phi: f64,
    /// The point looked at, in the display frame (m).
    pub target: [f64; 3],
    /// Offset of the target (m).
    pub target_offset: [f64; 3],
    /// Orientation of the target (quaternion x, y, z, w).
    pub target_orientation: [f64; 4],
    /// Azimuth (°).
    pub theta_offset: f64,
    /// Vertical field of view (°).
    pub fovy: f64,
    /// Near clipping plane (m).
    pub near: f64,
    /// Far clipping plane (m).
    pub far: f64,
}

/// The 3D panel's scene settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct Scene {
    /// How frames are drawn.
    pub transforms: SceneTransforms,
}

/// How the 3D panel draws the transform frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct SceneTransforms {
    /// Frame names beside their axes.
    pub show_label: bool,
    /// Offset controls on frames.
    pub editable: bool,
    /// Transforms read ahead of playback.
    pub enable_preloading: bool,
}

/// Whether a frame or a topic is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Visibility {
    /// Shown.
    pub visible: bool,
}

/// The 3D panel's grid (a `foxglove.Grid` layer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct GridLayer {
    /// Shown.
    pub visible: bool,
    /// Fixed to its frame.
    pub frame_locked: bool,
    /// Shown in the layer list.
    pub label: String,
    /// The layer's id (the key it is stored under).
    pub instance_id: String,
    /// `foxglove.Grid`.
    pub layer_id: String,
    /// Side (m).
    pub size: f64,
    /// Cells per side.
    pub divisions: u32,
    /// Line width (px).
    pub line_width: f64,
    /// Line colour, `#rrggbb`.
    pub color: String,
    /// Position in the display frame (m).
    pub position: [f64; 3],
    /// Rotation (roll, pitch, yaw, °).
    pub rotation: [f64; 3],
}

/// A plot against time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct PlotConfig {
    /// The series.
    pub paths: Vec<PlotPath>,
    /// Time axis labels.
    pub show_x_axis_labels: bool,
    /// Value axis labels.
    pub show_y_axis_labels: bool,
    /// The legend.
    pub show_legend: bool,
    /// `floating` over the plot, or `left`/`top`.
    pub legend_display: String,
    /// Current values in the legend.
    pub show_plot_values_in_legend: bool,
    /// Zoom and time synchronised with the other plots.
    pub is_synced: bool,
    /// `timestamp`: the x axis is time.
    pub x_axis_val: String,
}

/// One series of a plot.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct PlotPath {
    /// The message path, `<topic>.<field>…`.
    pub value: String,
    /// Shown.
    pub enabled: bool,
    /// `receiveTime` (the log time) or `headerStamp`.
    pub timestamp_method: String,
    /// The legend's label.
    pub label: String,
}

/// A raw message view of one topic's latest message.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct RawMessagesConfig {
    /// The message path shown: a topic.
    pub topic_path: String,
    /// Diff against another message.
    pub diff_enabled: bool,
    /// `custom` or `previous message`.
    pub diff_method: String,
    /// What a custom diff compares with.
    pub diff_topic_path: String,
    /// Whole messages in a diff.
    pub show_full_message_for_diff: bool,
    /// `all` nodes expanded.
    pub expansion: String,
}

impl FoxgloveLayout {
    /// The layout for a recording with `topics`: a 3D panel beside the plots (force; TCP position and
    /// displacement when the recording has them), the events and the recorder's counters below them.
    pub fn for_recording(topics: &RecordingTopics) -> Self {
        let mut config_by_id = BTreeMap::new();
        let mut add = |name: &str, config: PanelConfig| -> String {
            let id = format!("{}!{name}", config.kind());
            config_by_id.insert(id.clone(), config);
            id
        };
        let scene = add("robot", PanelConfig::ThreeDee(Box::new(three_dee())));
        let mut plots = vec![add(
            "force",
            PanelConfig::Plot(plot(&topics.wrench, "wrench.force", "force", "N")),
        )];
        if let Some(t) = &topics.tcp_pose {
            plots.push(add(
                "tcp_position",
                PanelConfig::Plot(plot(t, "pose.position", "TCP", "m")),
            ));
        }
        if let Some(t) = &topics.tcp_displacement {
            plots.push(add(
                "tcp_displacement",
                PanelConfig::Plot(plot(t, "vector", "TCP displacement", "m")),
            ));
        }
        let raws: Vec<String> = [
            ("trial_events", &topics.events),
            ("recorder_stats", &topics.recorder_stats),
        ]
        .into_iter()
        .filter_map(|(name, topic)| Some(add(name, PanelConfig::RawMessages(raw(topic.as_ref()?)))))
        .collect();
        let right = match (even(plots, Direction::Column), even(raws, Direction::Row)) {
            (Some(plots), raws) => Some(split(plots, raws, Direction::Column, 70.0)),
            (None, raws) => raws,
        };
        Self {
            config_by_id,
            global_variables: GlobalVariables {},
            user_nodes: BTreeMap::from([(
                "wrench-arrow".to_string(),
                wrench_arrow(&topics.wrench, topics.tcp_pose.as_deref()),
            )]),
            playback_config: PlaybackConfig { speed: 1.0 },
            layout: split(LayoutNode::Panel(scene), right, Direction::Row, 50.0),
        }
    }
}

/// Writes the layout for `topics` as `dir/foxglove-layout.json`.
pub(crate) fn write(dir: &Path, topics: &RecordingTopics) -> Result<PathBuf> {
    let path = dir.join(FILE_NAME);
    let json = serde_json::to_vec_pretty(&FoxgloveLayout::for_recording(topics)).map_err(|source| {
        ReportError::Json {
            path: path.clone(),
            source,
        }
    })?;
    crate::files::write(&path, &json)?;
    Ok(path)
}

/// The summary's paragraph on the layout: what it shows and how to open it.
pub(crate) fn summary(topics: &RecordingTopics) -> String {
    let shown: Vec<&str> = [
        (true, "the force"),
        (topics.tcp_pose.is_some(), "the TCP position"),
        (topics.tcp_displacement.is_some(), "the TCP displacement"),
    ]
    .into_iter()
    .filter_map(|(has, what)| has.then_some(what))
    .collect();
    let messages: Vec<&str> = [
        (topics.events.is_some(), "the trial events"),
        (topics.recorder_stats.is_some(), "the recorder's counters"),
    ]
    .into_iter()
    .filter_map(|(has, what)| has.then_some(what))
    .collect();
    let messages = match messages[..] {
        [] => String::new(),
        _ => format!("; {}", messages.join(" and ")),
    };
    format!(
        "\n## Foxglove\n\n[{FILE_NAME}]({FILE_NAME}): a layout for {} — the robot with its `{TCP_FRAME}` and \
         `{TCP_MEASURED_FRAME}` frames and the force at the TCP; plots of {} per axis{messages}. In Foxglove, \
         open the recording (File → Open local file), then import the layout (Layouts → Import from file).\n",
        crate::escape::markdown(&topics.file),
        shown.join(", "),
    )
}

/// `first` and `second` split `direction`-wise, `percentage` of the space for the first; `first` alone
/// if there is no second.
fn split(first: LayoutNode, second: Option<LayoutNode>, direction: Direction, percentage: f64) -> LayoutNode {
    match second {
        Some(second) => LayoutNode::Split(Box::new(Split {
            first,
            second,
            direction,
            split_percentage: percentage,
        })),
        None => first,
    }
}

/// The panels `ids` in an even row or column (none if there are none).
fn even(ids: Vec<String>, direction: Direction) -> Option<LayoutNode> {
    let n = ids.len();
    ids.into_iter().enumerate().rev().fold(None, |rest, (i, id)| {
        Some(split(
            LayoutNode::Panel(id),
            rest,
            direction,
            100.0 / (n - i) as f64,
        ))
    })
}

fn three_dee() -> ThreeDeeConfig {
    let visible = Visibility { visible: true };
    ThreeDeeConfig {
        // A metre-sized arm seen from the front-left, above.
        camera_state: CameraState {
            distance: 2.5,
            perspective: true,
            phi: 60.0,
            target: [0.0; 3],
            target_offset: [0.0, 0.0, 0.4],
            target_orientation: [0.0, 0.0, 0.0, 1.0],
            theta_offset: 45.0,
            fovy: 45.0,
            near: 0.01,
            far: 5000.0,
        },
        follow_mode: "follow-none".into(),
        scene: Scene {
            transforms: SceneTransforms {
                show_label: true,
                editable: false,
                enable_preloading: true,
            },
        },
        transforms: [TCP_FRAME, TCP_MEASURED_FRAME]
            .into_iter()
            .map(|f| (format!("frame:{f}"), visible))
            .collect(),
        topics: [
            ROBOT_DESCRIPTION_TOPIC,
            TF_TOPIC,
            TF_STATIC_TOPIC,
            WRENCH_ARROW_TOPIC,
        ]
        .into_iter()
        .map(|t| (t.to_string(), visible))
        .collect(),
        layers: BTreeMap::from([(
            "grid".to_string(),
            GridLayer {
                visible: true,
                frame_locked: true,
                label: "Grid (10 cm)".into(),
                instance_id: "grid".into(),
                layer_id: "foxglove.Grid".into(),
                size: 2.0,
                divisions: 20,
                line_width: 1.0,
                color: "#248eff".into(),
                position: [0.0; 3],
                rotation: [0.0; 3],
            },
        )]),
    }
}

/// A plot of `<topic>.<field>.x|y|z`, labelled `<what> x (<unit>)`.
fn plot(topic: &str, field: &str, what: &str, unit: &str) -> PlotConfig {
    PlotConfig {
        paths: ["x", "y", "z"]
            .into_iter()
            .map(|axis| PlotPath {
                value: format!("{topic}.{field}.{axis}"),
                enabled: true,
                timestamp_method: "receiveTime".into(),
                label: format!("{what} {axis} ({unit})"),
            })
            .collect(),
        show_x_axis_labels: true,
        show_y_axis_labels: true,
        show_legend: true,
        legend_display: "floating".into(),
        show_plot_values_in_legend: true,
        is_synced: true,
        x_axis_val: "timestamp".into(),
    }
}

fn raw(topic: &str) -> RawMessagesConfig {
    RawMessagesConfig {
        topic_path: topic.into(),
        diff_enabled: false,
        diff_method: "custom".into(),
        diff_topic_path: String::new(),
        show_full_message_for_diff: false,
        expansion: "all".into(),
    }
}

/// The user script that draws each wrench of `topic` as an arrow of its force from the origin of the
/// wrench's frame (the TCP), [`ARROW_M_PER_N`] long per newton.
fn wrench_arrow(topic: &str, tcp_pose: Option<&str>) -> UserScript {
    // A JSON string is a TypeScript string literal.
    let topic = serde_json::to_string(topic).unwrap_or_default();
    let output = serde_json::to_string(WRENCH_ARROW_TOPIC).unwrap_or_default();
    // The force and the tracker's TCP are both in the robot's base frame (the analysis takes them so):
    // the arrow starts at the last TCP position, in the wrench's frame.
    let (inputs, event, at_tcp) = match tcp_pose.map(|t| serde_json::to_string(t).unwrap_or_default()) {
        Some(tcp) => (
            format!("[{topic}, {tcp}]"),
            format!("Input<{topic}> | Input<{tcp}>"),
            format!(
                "  if (event.topic === {tcp}) {{\n    tcp = event.message.pose.position;\n    return undefined;\n  }}\n"
            ),
        ),
        None => (format!("[{topic}]"), format!("Input<{topic}>"), String::new()),
    };
    let source_code = format!(
        r#"// Written by nullstiff (analyze report): the force of {topic} as an arrow at the TCP
// (the last position of the tracker's TCP, in the same base frame), {ARROW_M_PER_N} m per newton.
import {{ Input }} from "./types.ts";
import {{ SceneUpdate }} from "@foxglove/schemas";

export const inputs = {inputs};
export const output = {output};

const M_PER_N = {ARROW_M_PER_N};
let tcp = {{ x: 0, y: 0, z: 0 }};

export default function script(event: {event}): SceneUpdate | undefined {{
{at_tcp}  const {{ header, wrench }} = (event as Input<{topic}>).message;
  const {{ x, y, z }} = wrench.force;
  const n = Math.hypot(x, y, z);
  // An arrow points along its pose's x axis: the rotation of x onto the force.
  let q = {{ x: 0, y: 0, z: 0, w: 1 }};
  if (n > 0) {{
    const w = 1 + x / n;
    q = w < 1e-9 ? {{ x: 0, y: 0, z: 1, w: 0 }} : {{ x: 0, y: -z / n, z: y / n, w }};
    const s = Math.hypot(q.x, q.y, q.z, q.w);
    q = {{ x: q.x / s, y: q.y / s, z: q.z / s, w: q.w / s }};
  }}
  const length = n * M_PER_N;
  return {{
    deletions: [],
    entities: [
      {{
        timestamp: event.receiveTime,
        frame_id: header.frame_id,
        id: "force",
        lifetime: {{ sec: 0, nsec: 0 }},
        frame_locked: true,
        metadata: [{{ key: "force_n", value: n.toFixed(2) }}],
        arrows: [
          {{
            pose: {{ position: {{ x: tcp.x, y: tcp.y, z: tcp.z }}, orientation: q }},
            shaft_length: length * 0.8,
            shaft_diameter: 0.01,
            head_length: length * 0.2,
            head_diameter: 0.025,
            color: {{ r: 1, g: 0.3, b: 0.1, a: 1 }},
          }},
        ],
        cubes: [],
        spheres: [],
        cylinders: [],
        lines: [],
        triangles: [],
        texts: [],
        models: [],
      }},
    ],
  }};
}}
"#
    );
    UserScript {
        name: "Wrench arrow".into(),
        source_code,
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use super::*;

    fn topics(displacement: bool) -> RecordingTopics {
        RecordingTopics {
            file: "trial.mcap".into(),
            wrench: "/ft/wrench".into(),
            tcp_pose: Some("/tracker/pose".into()),
            tcp_displacement: displacement.then(|| "/tracker/displacement".into()),
            events: Some("/trial/events".into()),
            recorder_stats: Some("/recorder/stats".into()),
        }
    }

    fn plot_values(layout: &FoxgloveLayout) -> BTreeSet<String> {
        layout
            .config_by_id
            .values()
            .filter_map(|c| match c {
                PanelConfig::Plot(p) => Some(p.paths.iter().map(|p| p.value.clone())),
                _ => None,
            })
            .flatten()
            .collect()
    }

    fn leaves(node: &LayoutNode, out: &mut Vec<String>) {
        match node {
            LayoutNode::Panel(id) => out.push(id.clone()),
            LayoutNode::Split(s) => {
                leaves(&s.first, out);
                leaves(&s.second, out);
            }
        }
    }

    #[test]
    fn the_recordings_topics_are_in_the_panels_that_show_them() {
        let topics = topics(true);
        let layout = FoxgloveLayout::for_recording(&topics);
        let values = plot_values(&layout);
        for v in [
            "/ft/wrench.wrench.force.x",
            "/ft/wrench.wrench.force.z",
            "/tracker/pose.pose.position.y",
            "/tracker/displacement.vector.x",
        ] {
            assert!(values.contains(v), "{v} not in {values:?}");
        }
        assert!(!values.iter().any(|v| v.starts_with("/wrench")));
        let PanelConfig::RawMessages(events) = &layout.config_by_id["RawMessages!trial_events"] else {
            panic!("the events are not a raw message view");
        };
        assert_eq!(events.topic_path, "/trial/events");
        let PanelConfig::RawMessages(stats) = &layout.config_by_id["RawMessages!recorder_stats"] else {
            panic!("the recorder's counters are not a raw message view");
        };
        assert_eq!(stats.topic_path, "/recorder/stats");
        let PanelConfig::ThreeDee(scene) = &layout.config_by_id["3D!robot"] else {
            panic!("no 3D panel");
        };
        for t in [
            ROBOT_DESCRIPTION_TOPIC,
            TF_TOPIC,
            TF_STATIC_TOPIC,
            WRENCH_ARROW_TOPIC,
        ] {
            assert!(scene.topics[t].visible, "{t}");
        }
        assert!(scene.transforms["frame:tcp"].visible);
        assert!(scene.transforms["frame:tcp_measured"].visible);
        // The arrow is drawn from the recording's wrench topic.
        let script = &layout.user_nodes["wrench-arrow"].source_code;
        let inputs = match &topics.tcp_pose {
            Some(tcp) => format!(r#"export const inputs = ["/ft/wrench", "{tcp}"];"#),
            None => r#"export const inputs = ["/ft/wrench"];"#.to_string(),
        };
        assert!(script.contains(&inputs), "{script}");
        assert!(script.contains(r#"Input<"/ft/wrench">"#));
        assert!(script.contains(&format!("export const output = \"{WRENCH_ARROW_TOPIC}\";")));
        // Every panel is placed once, and each id names its kind.
        let mut placed = Vec::new();
        leaves(&layout.layout, &mut placed);
        placed.sort();
        assert_eq!(placed, layout.config_by_id.keys().cloned().collect::<Vec<_>>());
        for (id, config) in &layout.config_by_id {
            assert_eq!(id.split_once('!').map(|(k, _)| k), Some(config.kind()), "{id}");
        }
    }

    #[test]
    fn a_recording_without_a_displacement_topic_has_no_displacement_plot() {
        let layout = FoxgloveLayout::for_recording(&topics(false));
        assert!(!layout.config_by_id.contains_key("Plot!tcp_displacement"));
        assert!(!plot_values(&layout).iter().any(|v| v.contains("displacement")));
        let bare = FoxgloveLayout::for_recording(&RecordingTopics {
            wrench: "/wrench".into(),
            ..RecordingTopics::default()
        });
        assert_eq!(
            bare.config_by_id.keys().collect::<Vec<_>>(),
            ["3D!robot", "Plot!force"]
        );
        let LayoutNode::Split(root) = &bare.layout else {
            panic!("the 3D panel and the plot are not side by side");
        };
        assert_eq!(root.first, LayoutNode::Panel("3D!robot".into()));
        assert_eq!(root.second, LayoutNode::Panel("Plot!force".into()));
    }

    #[test]
    fn the_json_round_trips_through_the_typed_layout() {
        for displacement in [true, false] {
            let layout = FoxgloveLayout::for_recording(&topics(displacement));
            let json = serde_json::to_string_pretty(&layout).unwrap();
            let back: FoxgloveLayout = serde_json::from_str(&json).unwrap();
            assert_eq!(back, layout);
            // Each panel's config comes back as the kind its id says.
            for (id, config) in &back.config_by_id {
                assert!(id.starts_with(&format!("{}!", config.kind())), "{id}");
            }
        }
    }

    #[test]
    fn the_summary_names_only_what_the_layout_shows_and_escapes_the_file() {
        let all = summary(&RecordingTopics {
            file: "a_b.mcap".into(),
            ..topics(true)
        });
        assert!(all.contains("a\\_b.mcap"), "{all}");
        assert!(all.contains("the TCP displacement per axis; the trial events and the recorder's counters."));
        let bare = summary(&RecordingTopics {
            wrench: "/wrench".into(),
            ..RecordingTopics::default()
        });
        assert!(
            bare.contains("plots of the force per axis. In Foxglove"),
            "{bare}"
        );
    }

    #[test]
    fn plot_columns_share_the_height_evenly() {
        let Some(LayoutNode::Split(top)) = even(vec!["a".into(), "b".into(), "c".into()], Direction::Column)
        else {
            panic!("three panels are not split");
        };
        assert!((top.split_percentage - 100.0 / 3.0).abs() < 1e-12);
        let LayoutNode::Split(rest) = &top.second else {
            panic!("the last two are not split");
        };
        assert_eq!(rest.split_percentage, 50.0);
        assert_eq!(rest.second, LayoutNode::Panel("c".into()));
        assert_eq!(
            even(vec!["a".into()], Direction::Row),
            Some(LayoutNode::Panel("a".into()))
        );
    }
}
