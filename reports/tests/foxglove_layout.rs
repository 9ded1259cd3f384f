//! The Foxglove layout against the keys of layouts exported by a recent Foxglove app: the same
//! top-level shape, and for each panel kind only keys an export (or Foxglove's SDK layout model, where
//! no export shows one) uses there. Foxglove publishes no schema for this format; the keys are listed
//! in `fixtures/foxglove/exported-keys.json`, with the files they come from.

use std::collections::BTreeSet;

use nullstiff_reports::{FoxgloveLayout, RecordingTopics};
use serde::Deserialize;
use serde_json::{Map, Value};

/// `exported-keys.json`: where in a layout (`config`, `cameraState`, `topics.*`, …) which keys occur,
/// per panel kind.
#[derive(Deserialize)]
struct Keys {
    layout: BTreeSet<String>,
    split: BTreeSet<String>,
    exported: std::collections::BTreeMap<String, std::collections::BTreeMap<String, BTreeSet<String>>>,
    sdk_model: SdkModel,
}

#[derive(Deserialize)]
struct SdkModel {
    #[serde(rename = "3D")]
    three_dee: std::collections::BTreeMap<String, BTreeSet<String>>,
    #[serde(rename = "Plot")]
    plot: std::collections::BTreeMap<String, BTreeSet<String>>,
    #[serde(rename = "RawMessages")]
    raw_messages: std::collections::BTreeMap<String, BTreeSet<String>>,
    #[serde(rename = "userNodes.*")]
    user_nodes: BTreeSet<String>,
}

impl Keys {
    fn load() -> Self {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/foxglove/exported-keys.json"
        );
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    /// The keys allowed at `place` of a `kind` panel: those of an export, else of the SDK's model.
    fn allowed(&self, kind: &str, place: &str) -> BTreeSet<String> {
        let sdk = match kind {
            "3D" => &self.sdk_model.three_dee,
            "Plot" => &self.sdk_model.plot,
            "RawMessages" => &self.sdk_model.raw_messages,
            _ => panic!("no keys for panel kind {kind}"),
        };
        let exported = self.exported.get(kind).and_then(|k| k.get(place));
        let sdk = sdk.get(place);
        assert!(
            exported.is_some() || sdk.is_some(),
            "no keys listed for {kind} {place}"
        );
        exported.into_iter().chain(sdk).flatten().cloned().collect()
    }
}

fn object(v: &Value) -> &Map<String, Value> {
    v.as_object().unwrap_or_else(|| panic!("not an object: {v}"))
}

fn keys(v: &Value) -> BTreeSet<String> {
    object(v).keys().cloned().collect()
}

fn assert_subset(kind: &str, place: &str, used: BTreeSet<String>, allowed: &BTreeSet<String>) {
    let unknown: Vec<_> = used.difference(allowed).collect();
    assert!(
        unknown.is_empty(),
        "{kind} {place}: {unknown:?} are not keys Foxglove uses there ({allowed:?})"
    );
}

fn check_splits(node: &Value, keys_of_split: &BTreeSet<String>) {
    if let Value::Object(split) = node {
        assert_eq!(&split.keys().cloned().collect::<BTreeSet<_>>(), keys_of_split);
        assert!(matches!(split["direction"].as_str(), Some("row" | "column")));
        check_splits(&split["first"], keys_of_split);
        check_splits(&split["second"], keys_of_split);
    } else {
        assert!(node.is_string(), "a layout leaf is a panel id: {node}");
    }
}

fn layout_json(displacement: bool) -> Value {
    let topics = RecordingTopics {
        file: "trial.mcap".into(),
        wrench: "/wrench".into(),
        tcp_pose: Some("/tcp_pose".into()),
        tcp_displacement: displacement.then(|| "/tcp_displacement".into()),
        events: Some("/trial/events".into()),
        recorder_stats: Some("/recorder/stats".into()),
    };
    serde_json::to_value(FoxgloveLayout::for_recording(&topics)).unwrap()
}

#[test]
fn the_layout_has_the_shape_and_keys_of_one_foxglove_exports() {
    let known = Keys::load();
    for displacement in [true, false] {
        let layout = layout_json(displacement);
        assert_eq!(keys(&layout), known.layout);
        check_splits(&layout["layout"], &known.split);
        for script in object(&layout["userNodes"]).values() {
            assert_subset("userNodes", "*", keys(script), &known.sdk_model.user_nodes);
        }
        let mut kinds = BTreeSet::new();
        for (id, config) in object(&layout["configById"]) {
            let (kind, _) = id.split_once('!').unwrap();
            kinds.insert(kind.to_string());
            // A panel's own keys are those an export uses for its kind (the SDK's model where no
            // export has the kind).
            let top = match known.exported.get(kind) {
                Some(places) => places["config"].clone(),
                None => known.allowed(kind, "config"),
            };
            assert_subset(kind, "config", keys(config), &top);
            match kind {
                "3D" => {
                    for place in ["cameraState", "scene"] {
                        assert_subset(kind, place, keys(&config[place]), &known.allowed(kind, place));
                    }
                    let transforms = &config["scene"]["transforms"];
                    assert_subset(
                        kind,
                        "scene.transforms",
                        keys(transforms),
                        &known.allowed(kind, "scene.transforms"),
                    );
                    for place in ["transforms", "topics", "layers"] {
                        let allowed = known.allowed(kind, &format!("{place}.*"));
                        for v in object(&config[place]).values() {
                            assert_subset(kind, place, keys(v), &allowed);
                        }
                    }
                }
                "Plot" => {
                    let allowed = known.allowed(kind, "paths[]");
                    for path in config["paths"].as_array().unwrap() {
                        assert_subset(kind, "paths[]", keys(path), &allowed);
                    }
                }
                "RawMessages" => {}
                other => panic!("unexpected panel kind {other}"),
            }
        }
        assert_eq!(
            kinds,
            BTreeSet::from(["3D", "Plot", "RawMessages"].map(String::from))
        );
    }
}

#[test]
fn the_frames_and_topics_the_viewer_needs_are_shown() {
    let layout = layout_json(true);
    let scene = &layout["configById"]["3D!robot"];
    for topic in [
        "/robot_description",
        "/tf",
        "/tf_static",
        "/foxglove_script/wrench_arrow",
    ] {
        assert_eq!(scene["topics"][topic]["visible"], true, "{topic}");
    }
    for frame in ["frame:tcp", "frame:tcp_measured"] {
        assert_eq!(scene["transforms"][frame]["visible"], true, "{frame}");
    }
    let plotted: BTreeSet<&str> = object(&layout["configById"])
        .values()
        .filter_map(|c| c.get("paths"))
        .flat_map(|p| p.as_array().unwrap())
        .map(|p| p["value"].as_str().unwrap())
        .collect();
    for axis in ["x", "y", "z"] {
        assert!(plotted.contains(format!("/wrench.wrench.force.{axis}").as_str()));
        assert!(plotted.contains(format!("/tcp_pose.pose.position.{axis}").as_str()));
        assert!(plotted.contains(format!("/tcp_displacement.vector.{axis}").as_str()));
    }
}
