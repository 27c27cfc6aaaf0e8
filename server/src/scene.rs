//! What Foxglove shows of a robot, as messages of its well-known schemas in JSON: the arm's
//! link frames from the measured joint angles (`foxglove.FrameTransforms`), the arm itself
//! and the human force as an arrow (`foxglove.SceneUpdate`), and the poses and paths
//! (`foxglove.PoseInFrame`, `foxglove.PosesInFrame`). The same messages go live
//! ([`crate::foxglove`]) and into a run's MCAP file ([`crate::record`]), so a recorded run
//! replays as it looked live.
//!
//! Frames are named per robot: `<robot>/lwr_link_0` (the base, where every position of the
//! contract is expressed) to `<robot>/lwr_link_7`, then `<robot>/flange` (the link 7 origin,
//! the point the contract's `p` is). The link names are the URDF's ([`sim::URDF`]), so
//! Foxglove's URDF layer with the frame prefix `<robot>/` draws the same arm.

use contract::Sample;
use serde_json::{Value, json};

/// The joints of the LWR4+ as the URDF has them: each one's origin in its parent link frame
/// and its axis (the origins carry no rotation).
fn joints() -> [([f64; 3], [f64; 3]); 7] {
    let chain = sim::isir();
    std::array::from_fn(|i| {
        let j = &chain.joints[i];
        (
            [j.origin.x, j.origin.y, j.origin.z],
            [j.axis.x, j.axis.y, j.axis.z],
        )
    })
}

/// The frame of link `i` (0 = the base) of `robot`.
pub fn link_frame(robot: &str, i: usize) -> String {
    format!("{robot}/lwr_link_{i}")
}

/// The base frame of `robot`: every position of the contract is in it.
pub fn base_frame(robot: &str) -> String {
    link_frame(robot, 0)
}

/// The flange frame of `robot` (the link 7 origin).
pub fn flange_frame(robot: &str) -> String {
    format!("{robot}/flange")
}

/// Foxglove's time of `ns` since the Unix epoch.
pub fn time_json(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A pose at `p` with no rotation.
pub fn pose_json(p: [f64; 3]) -> Value {
    oriented_pose_json(p, None)
}

/// A pose at `p` with the orientation `q` (the contract's `[w, x, y, z]`; none: no rotation).
pub fn oriented_pose_json(p: [f64; 3], q: Option<[f64; 4]>) -> Value {
    let [w, x, y, z] = q.unwrap_or([1.0, 0.0, 0.0, 0.0]);
    json!({
        "position": {"x": p[0], "y": p[1], "z": p[2]},
        "orientation": {"x": x, "y": y, "z": z, "w": w},
    })
}

/// `foxglove.PoseInFrame` at `p` with the orientation `q` (`[w, x, y, z]`, when the robot
/// reports it) in `robot`'s base frame.
pub fn pose_in_frame(robot: &str, time: u64, p: [f64; 3], q: Option<[f64; 4]>) -> Value {
    json!({"timestamp": time_json(time), "frame_id": base_frame(robot), "pose": oriented_pose_json(p, q)})
}

/// `foxglove.PosesInFrame` through `points` in `robot`'s base frame.
pub fn poses_in_frame(robot: &str, time: u64, points: impl Iterator<Item = [f64; 3]>) -> Value {
    let poses: Vec<Value> = points.map(pose_json).collect();
    json!({"timestamp": time_json(time), "frame_id": base_frame(robot), "poses": poses})
}

/// The unit quaternion `[x, y, z, w]` of a rotation by `angle` about the unit `axis`.
fn axis_angle(axis: [f64; 3], angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [axis[0] * s, axis[1] * s, axis[2] * s, c]
}

/// One parent-to-child frame of the arm: the parent frame, the child, the translation (m) and
/// the rotation `[x, y, z, w]`.
pub type LinkTransform = (String, String, [f64; 3], [f64; 4]);

/// The arm's frames of `robot` at joint angles `q`: base to link 1, ..., link 6 to link 7,
/// link 7 to the flange (identity), each parent to child.
pub fn link_transforms(robot: &str, q: &[f64; 7]) -> Vec<LinkTransform> {
    let mut transforms: Vec<LinkTransform> = joints()
        .iter()
        .zip(q)
        .enumerate()
        .map(|(i, ((origin, axis), angle))| {
            (
                link_frame(robot, i),
                link_frame(robot, i + 1),
                *origin,
                axis_angle(*axis, *angle),
            )
        })
        .collect();
    transforms.push((
        link_frame(robot, 7),
        flange_frame(robot),
        [0.0; 3],
        [0.0, 0.0, 0.0, 1.0],
    ));
    transforms
}

/// `foxglove.FrameTransforms` of `robot` at joint angles `q` ([`link_transforms`]).
pub fn frame_transforms(robot: &str, time: u64, q: &[f64; 7]) -> Value {
    let t = time_json(time);
    let transforms: Vec<Value> = link_transforms(robot, q)
        .into_iter()
        .map(|(parent, child, o, r)| {
            json!({
                "timestamp": t,
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": {"x": o[0], "y": o[1], "z": o[2]},
                "rotation": {"x": r[0], "y": r[1], "z": r[2], "w": r[3]},
            })
        })
        .collect();
    json!({"transforms": transforms})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

/// One entity of a `foxglove.SceneUpdate`, with only `cylinders` or `arrows` set.
fn entity(
    time: u64,
    frame: String,
    id: String,
    cylinders: Vec<Value>,
    arrows: Vec<Value>,
) -> Value {
    json!({
        "timestamp": time_json(time),
        "frame_id": frame,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": true,
        "metadata": [],
        "arrows": arrows,
        "cubes": [],
        "spheres": [],
        "cylinders": cylinders,
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    })
}

/// The arm as a `foxglove.SceneUpdate`: one entity per link, locked to its frame, a cylinder
/// from the link's joint to the next one (link 7: the flange plate). Forever (lifetime 0):
/// the frames move it.
pub fn arm(robot: &str, time: u64) -> Value {
    let j = joints();
    let grey = color(0.85, 0.55, 0.15, 1.0);
    let entities: Vec<Value> = (0..8)
        .map(|i| {
            // Link i reaches from its own origin to the next joint's (along its z axis).
            let length = if i < 7 { j[i].0[2] } else { 0.03 };
            let radius = if i == 0 { 0.07 } else { 0.06 };
            let cylinder = json!({
                "pose": pose_json([0.0, 0.0, length / 2.0]),
                "size": {"x": 2.0 * radius, "y": 2.0 * radius, "z": length},
                "bottom_scale": 1.0,
                "top_scale": if i == 7 { 1.0 } else { 0.9 },
                "color": grey,
            });
            entity(
                time,
                link_frame(robot, i),
                format!("{robot}/link_{i}"),
                vec![cylinder],
                vec![],
            )
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

/// Arrow length per newton, m.
pub const ARROW_M_PER_N: f64 = 0.01;

/// The human force at the flange as a `foxglove.SceneUpdate` arrow (entity `<robot>/force`,
/// in the base frame): the contract's `f_ext`, 1 cm per newton, from `p`. No force, no
/// arrow.
pub fn force(robot: &str, time: u64, s: &Sample) -> Value {
    let f = s.f_ext;
    let n = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    let arrows = if n > 0.5 && n.is_finite() {
        // The rotation taking +x (the arrow's direction) onto f / |f|.
        let d = [f[0] / n, f[1] / n, f[2] / n];
        let (axis, angle) = {
            let c = [0.0, -d[2], d[1]]; // x cross d
            let s = (c[1] * c[1] + c[2] * c[2]).sqrt();
            if s < 1e-9 {
                (
                    [0.0, 0.0, 1.0],
                    if d[0] > 0.0 {
                        0.0
                    } else {
                        std::f64::consts::PI
                    },
                )
            } else {
                ([0.0, c[1] / s, c[2] / s], s.atan2(d[0]))
            }
        };
        let r = axis_angle(axis, angle);
        let length = (n * ARROW_M_PER_N).min(0.5);
        vec![json!({
            "pose": {
                "position": {"x": s.p[0], "y": s.p[1], "z": s.p[2]},
                "orientation": {"x": r[0], "y": r[1], "z": r[2], "w": r[3]},
            },
            "shaft_length": length * 0.8,
            "shaft_diameter": 0.012,
            "head_length": length * 0.2,
            "head_diameter": 0.03,
            "color": color(0.9, 0.1, 0.1, 1.0),
        })]
    } else {
        vec![]
    };
    json!({
        "deletions": [],
        "entities": [entity(time, base_frame(robot), format!("{robot}/force"), vec![], arrows)],
    })
}

const TIME_SCHEMA: &str = r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;
const VECTOR3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUATERNION: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;
const COLOR: &str = r#"{"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}}}"#;

fn pose_schema() -> String {
    format!(
        r#"{{"type":"object","properties":{{"position":{VECTOR3},"orientation":{QUATERNION}}}}}"#
    )
}

/// A well-known schema of Foxglove's as JSON Schema: its name and its text.
pub struct FoxgloveSchema {
    /// `foxglove.PoseInFrame`, ...
    pub name: &'static str,
    /// The JSON Schema.
    pub json: String,
}

/// `foxglove.PoseInFrame`.
pub fn pose_in_frame_schema() -> FoxgloveSchema {
    FoxgloveSchema {
        name: "foxglove.PoseInFrame",
        json: format!(
            r#"{{"title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME_SCHEMA},"frame_id":{{"type":"string"}},"pose":{}}}}}"#,
            pose_schema()
        ),
    }
}

/// `foxglove.PosesInFrame`.
pub fn poses_in_frame_schema() -> FoxgloveSchema {
    FoxgloveSchema {
        name: "foxglove.PosesInFrame",
        json: format!(
            r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME_SCHEMA},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{}}}}}}}"#,
            pose_schema()
        ),
    }
}

/// `foxglove.FrameTransforms`.
pub fn frame_transforms_schema() -> FoxgloveSchema {
    let transform = format!(
        r#"{{"type":"object","properties":{{"timestamp":{TIME_SCHEMA},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VECTOR3},"rotation":{QUATERNION}}}}}"#
    );
    FoxgloveSchema {
        name: "foxglove.FrameTransforms",
        json: format!(
            r#"{{"title":"foxglove.FrameTransforms","type":"object","properties":{{"transforms":{{"type":"array","items":{transform}}}}}}}"#
        ),
    }
}

/// `foxglove.SceneUpdate`, with the primitives this module uses (cylinders, arrows) spelt
/// out and the others as arrays.
pub fn scene_update_schema() -> FoxgloveSchema {
    let pose = pose_schema();
    let cylinder = format!(
        r#"{{"type":"object","properties":{{"pose":{pose},"size":{VECTOR3},"bottom_scale":{{"type":"number"}},"top_scale":{{"type":"number"}},"color":{COLOR}}}}}"#
    );
    let arrow = format!(
        r#"{{"type":"object","properties":{{"pose":{pose},"shaft_length":{{"type":"number"}},"shaft_diameter":{{"type":"number"}},"head_length":{{"type":"number"}},"head_diameter":{{"type":"number"}},"color":{COLOR}}}}}"#
    );
    let others = [
        "cubes",
        "spheres",
        "lines",
        "triangles",
        "texts",
        "models",
        "metadata",
    ]
    .map(|k| format!(r#""{k}":{{"type":"array"}}"#))
    .join(",");
    let entity = format!(
        r#"{{"type":"object","properties":{{"timestamp":{TIME_SCHEMA},"frame_id":{{"type":"string"}},"id":{{"type":"string"}},"lifetime":{TIME_SCHEMA},"frame_locked":{{"type":"boolean"}},"cylinders":{{"type":"array","items":{cylinder}}},"arrows":{{"type":"array","items":{arrow}}},{others}}}}}"#
    );
    let deletion = format!(
        r#"{{"type":"object","properties":{{"timestamp":{TIME_SCHEMA},"type":{{"type":"integer"}},"id":{{"type":"string"}}}}}}"#
    );
    FoxgloveSchema {
        name: "foxglove.SceneUpdate",
        json: format!(
            r#"{{"title":"foxglove.SceneUpdate","type":"object","properties":{{"deletions":{{"type":"array","items":{deletion}}},"entities":{{"type":"array","items":{entity}}}}}}}"#
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_carries_the_contracts_orientation_in_foxglove_order() {
        // The contract's quaternions are [w, x, y, z]; Foxglove's are {x, y, z, w}.
        let q = [0.5, -0.5, 0.5, 0.5];
        let m = pose_in_frame("lwr", 7, [0.1, 0.2, 0.3], Some(q));
        let o = &m["pose"]["orientation"];
        assert_eq!(
            [
                o["w"].clone(),
                o["x"].clone(),
                o["y"].clone(),
                o["z"].clone()
            ],
            [json!(0.5), json!(-0.5), json!(0.5), json!(0.5)]
        );
        assert_eq!(m["pose"]["position"]["z"], json!(0.3));
        let none = pose_in_frame("lwr", 7, [0.1, 0.2, 0.3], None);
        assert_eq!(none["pose"]["orientation"]["w"], json!(1.0));
        assert_eq!(none["pose"]["orientation"]["x"], json!(0.0));
    }

    /// The flange position the transforms chain to, composed here as rotation matrices
    /// (not quaternions): base to link 1 to ... to the flange.
    fn chained_flange(tf: &Value, robot: &str) -> [f64; 3] {
        let ts = tf["transforms"].as_array().unwrap();
        let mut frame = base_frame(robot);
        let mut r = nalgebra::Matrix3::<f64>::identity();
        let mut p = nalgebra::Vector3::<f64>::zeros();
        while let Some(t) = ts.iter().find(|t| t["parent_frame_id"] == frame.as_str()) {
            let v = |o: &Value, k: &str| o[k].as_f64().unwrap();
            let tr = &t["translation"];
            let q = &t["rotation"];
            let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                v(q, "w"),
                v(q, "x"),
                v(q, "y"),
                v(q, "z"),
            ))
            .to_rotation_matrix()
            .into_inner();
            p += r * nalgebra::Vector3::new(v(tr, "x"), v(tr, "y"), v(tr, "z"));
            r *= rot;
            frame = t["child_frame_id"].as_str().unwrap().to_string();
        }
        assert_eq!(frame, flange_frame(robot), "the chain ends at the flange");
        [p.x, p.y, p.z]
    }

    #[test]
    fn the_transforms_chain_from_the_base_to_the_simulators_flange() {
        // The oracle: the simulator's own forward kinematics (sim::Chain::flange).
        let chain = sim::isir();
        for q in [
            [0.0; 7],
            [0.3, 0.8, -0.4, -1.2, 0.5, 0.9, -0.7],
            [-1.0, -0.5, 1.2, 1.4, -2.0, -1.1, 2.5],
        ] {
            let tf = frame_transforms("lwr", 5, &q);
            assert_eq!(tf["transforms"].as_array().unwrap().len(), 8);
            let got = chained_flange(&tf, "lwr");
            let want = chain
                .flange(&nalgebra::SVector::<f64, 7>::from(q))
                .translation;
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() < 1e-12, "{q:?}: {got:?} vs {want}");
            }
        }
    }

    #[test]
    fn the_force_arrow_points_along_the_force_and_scales_with_it() {
        for f in [
            [10.0, 0.0, 0.0],
            [0.0, -20.0, 0.0],
            [0.0, 0.0, 5.0],
            [-3.0, 4.0, 12.0],
            [-8.0, 0.0, 0.0],
        ] {
            let s = Sample {
                f_ext: f,
                p: [0.5, 0.1, 0.4],
                ..Sample::default()
            };
            let msg = force("lwr", 1, &s);
            let a = &msg["entities"][0]["arrows"][0];
            let q = &a["pose"]["orientation"];
            let v = |k: &str| q[k].as_f64().unwrap();
            let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                v("w"),
                v("x"),
                v("y"),
                v("z"),
            ));
            let dir = rot * nalgebra::Vector3::x();
            let n = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            for k in 0..3 {
                assert!((dir[k] - f[k] / n).abs() < 1e-12, "{f:?}: {dir}");
            }
            let length = a["shaft_length"].as_f64().unwrap() + a["head_length"].as_f64().unwrap();
            assert!((length - n * ARROW_M_PER_N).abs() < 1e-12);
        }
        let quiet = force("lwr", 1, &Sample::default());
        assert!(
            quiet["entities"][0]["arrows"]
                .as_array()
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn the_schemas_are_json() {
        for s in [
            pose_in_frame_schema(),
            poses_in_frame_schema(),
            frame_transforms_schema(),
            scene_update_schema(),
        ] {
            let v: Value = serde_json::from_str(&s.json).unwrap();
            assert_eq!(v["title"], s.name);
        }
    }
}
