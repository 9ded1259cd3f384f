//! The in-place CDR readers on any bytes: where one answers, the general decoder decodes the same
//! message to the same stamp, frame and values.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_schemas::fast;
use nullstiff_schemas::ros::{JointState, PoseStamped, Vector3Stamped, WrenchStamped, decode};

fuzz_target!(|data: &[u8]| {
    if let Some(w) = fast::wrench(data, None) {
        let g: WrenchStamped = decode(data).expect("the general decoder refuses a wrench read in place");
        let (f, t) = (g.wrench.force, g.wrench.torque);
        assert_eq!((w.stamp, w.frame_id), (g.header.stamp, g.header.frame_id.as_bytes()));
        assert_eq!(w.values.map(f64::to_bits), [f.x, f.y, f.z, t.x, t.y, t.z].map(f64::to_bits));
    }
    if let Some(p) = fast::pose(data, None) {
        let g: PoseStamped = decode(data).expect("pose");
        let (x, q) = (g.pose.position, g.pose.orientation);
        assert_eq!((p.stamp, p.frame_id), (g.header.stamp, g.header.frame_id.as_bytes()));
        assert_eq!(p.values.map(f64::to_bits), [x.x, x.y, x.z, q.x, q.y, q.z, q.w].map(f64::to_bits));
    }
    if let Some(v) = fast::vector3(data, None) {
        let g: Vector3Stamped = decode(data).expect("vector3");
        assert_eq!((v.stamp, v.frame_id), (g.header.stamp, g.header.frame_id.as_bytes()));
    }
    if let Some(j) = fast::joint_state(data, None, None) {
        let g: JointState = decode(data).expect("joint state");
        assert_eq!((j.stamp, j.frame_id), (g.header.stamp, g.header.frame_id.as_bytes()));
        let position: Vec<u64> = j.position.iter().map(f64::to_bits).collect();
        assert_eq!(position, g.position.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        // A frame and names already known are compared instead of checked: the same answer, also
        // for a prefix of the message.
        for cut in [data.len(), data.len() / 2] {
            let d = &data[..cut];
            let known = fast::joint_state(d, Some(j.frame_id), Some(j.names));
            assert_eq!(known, fast::joint_state(d, None, None));
            // Requiring the known names gives the same answer where the names are those.
            let named = fast::joint_state_named(d, Some(j.frame_id), j.names);
            assert_eq!(named, fast::joint_state(d, None, None).filter(|k| k.names == j.names));
            assert_eq!(fast::wrench(d, Some(j.frame_id)), fast::wrench(d, None));
        }
    }
});
