//! Runs: a bridge's recording, its summary figures, and its MCAP file.
//!
//! The MCAP file of a run of `<robot>` holds, under `/phri/<robot>/` (the live Foxglove
//! server's topics, [`crate::scene`]): every sample on `state` (JSON, with a JSON Schema);
//! per sample, the actual and desired poses on `pose/actual` and `pose/desired`
//! (`foxglove.PoseInFrame`), the arm's link frames on `tf` (`foxglove.FrameTransforms`, from
//! the measured joint angles) and the human force arrow on `scene` (`foxglove.SceneUpdate`,
//! which also carries the arm's links, once at the start); and once, at the end, the whole
//! paths on `path/actual`, `path/desired` and (when the run's model is known)
//! `path/demonstrated` (`foxglove.PosesInFrame`). The URDF is attached (`lwr4plus.urdf`).
//! zstd chunks, with summary and indexes. A file is written under a temporary name, synced
//! and renamed: it exists whole or not at all.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use contract::RobotId;
use control::{Demonstration, DmpModel};

use crate::db::RunSummary;
use crate::scene;

/// A bridge's recording and its samples: the contract's types.
pub use contract::{Recording, RecordingKind, Sample as StateSample};

/// What the server derives from a recording.
pub trait RecordingExt {
    /// The figures of the run list.
    fn summary(&self) -> RunSummary;
    /// The executed path as a demonstration (what retraining learns from): the movement's
    /// measured positions against time.
    fn demonstration(&self) -> Result<Demonstration, control::DemoError>;
}

impl RecordingExt for Recording {
    fn summary(&self) -> RunSummary {
        let mut s = RunSummary {
            samples: self.samples.len(),
            dropped: self.dropped,
            complete: self.complete,
            min_k: f64::INFINITY,
            tank_min: f64::INFINITY,
            tank_max: f64::NEG_INFINITY,
            ..RunSummary::default()
        };
        s.gaps = self
            .samples
            .windows(2)
            .map(|w| w[1].seq.saturating_sub(w[0].seq + 1))
            .sum();
        let mut pushed = false;
        let (mut first, mut last) = (None, None);
        for m in self.movement() {
            first.get_or_insert(m.t);
            last = Some(m.t);
            s.final_tau = m.tau;
            s.min_k = s.min_k.min(m.k);
            pushed |= m.f.iter().any(|c| *c != 0.0);
            s.tank_min = s.tank_min.min(m.tank);
            s.tank_max = s.tank_max.max(m.tank);
        }
        for m in &self.samples {
            let f = (m.f_ext[0].powi(2) + m.f_ext[1].powi(2) + m.f_ext[2].powi(2)).sqrt();
            s.peak_force = s.peak_force.max(f);
        }
        if let (Some(a), Some(b)) = (first, last) {
            s.duration = b - a;
        }
        // The conditioned force of eq. (14) is zero inside its dead band: noise and the
        // estimate's bias never pass it, a person pushing does.
        s.intervened = self.kind == RecordingKind::Cycle && pushed;
        for v in [&mut s.min_k, &mut s.tank_min, &mut s.tank_max] {
            if !v.is_finite() {
                *v = 0.0;
            }
        }
        s
    }

    /// The executed trajectory, with its orientation when every sample of it has one (a
    /// link that reports the orientation): retraining then learns the orientation too.
    fn demonstration(&self) -> Result<Demonstration, control::DemoError> {
        let (t, p): (Vec<f64>, Vec<[f64; 3]>) = self.movement().map(|s| (s.t, s.p)).unzip();
        let q: Option<Vec<[f64; 4]>> = self.movement().map(|s| s.orientation).collect();
        match q {
            Some(q) => Demonstration::with_orientation(t, p, q),
            None => Demonstration::new(t, p),
        }
    }
}

/// The JSON Schema of `/phri/state` messages, generated from the contract.
pub fn state_schema() -> serde_json::Value {
    contract::schema::inline_schema::<StateSample>("phri.State")
}

/// A sample's log time: its wall clock, or its bridge time when that is unknown.
pub(crate) fn log_time(s: &StateSample) -> u64 {
    if s.stamp_ns != 0 {
        s.stamp_ns
    } else {
        (s.t.max(0.0) * 1e9) as u64
    }
}

/// The longest model drawn as the demonstrated path, s: a rollout is one point per ms.
pub const MAX_DRAWN_ROLLOUT_S: f64 = 600.0;

/// Writes `rec` of `robot` as MCAP into `dir`, atomically, under `name`, or `name` with
/// `-2`, `-3`, ... before the extension when that is taken: an existing file is never
/// replaced. Returns the file's name. `model` (the run's DMP) adds the demonstrated path.
pub fn write_mcap_unique(
    dir: &Path,
    name: &str,
    robot: &str,
    rec: &Recording,
    model: Option<&DmpModel>,
) -> anyhow::Result<String> {
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = write_to(&tmp, robot, rec, model).and_then(|()| {
        let stem = name.strip_suffix(".mcap").unwrap_or(name);
        for n in 1..10_000u32 {
            let candidate = if n == 1 {
                name.to_string()
            } else {
                format!("{stem}-{n}.mcap")
            };
            // A hard link fails on an existing name, where a rename would replace it.
            match std::fs::hard_link(&tmp, dir.join(&candidate)) {
                Ok(()) => return Ok(candidate),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e.into()),
            }
        }
        anyhow::bail!("no free name for {name}")
    });
    let _ = std::fs::remove_file(&tmp);
    let name = result?;
    std::fs::File::open(dir)?.sync_all()?;
    Ok(name)
}

/// The `phri.run` metadata of an MCAP file: robot, bridge, cycle, kind, complete, dropped
/// and model (the last four in files written since they were added).
pub fn read_metadata(path: &Path) -> anyhow::Result<BTreeMap<String, String>> {
    let bytes = std::fs::read(path)?;
    for record in mcap::read::LinearReader::new(&bytes)? {
        if let mcap::records::Record::Metadata(m) = record?
            && m.name == "phri.run"
        {
            return Ok(m.metadata);
        }
    }
    anyhow::bail!("no phri.run metadata")
}

fn write_to(
    tmp: &Path,
    robot: &str,
    rec: &Recording,
    model: Option<&DmpModel>,
) -> anyhow::Result<()> {
    let file = std::fs::File::create(tmp)?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library("phri-server")
        .create(BufWriter::new(file))?;
    let no_meta = BTreeMap::new();
    let state_schema = w.add_schema(
        "phri.State",
        "jsonschema",
        state_schema().to_string().as_bytes(),
    )?;
    let mut schema =
        |s: scene::FoxgloveSchema| w.add_schema(s.name, "jsonschema", s.json.as_bytes());
    let pose = schema(scene::pose_in_frame_schema())?;
    let poses = schema(scene::poses_in_frame_schema())?;
    let transforms = schema(scene::frame_transforms_schema())?;
    let scene_update = schema(scene::scene_update_schema())?;
    let topic = |what: &str| contract::recording::mcap_topic(robot, what);
    let state = w.add_channel(state_schema, &topic("state"), "json", &no_meta)?;
    let actual = w.add_channel(pose, &topic("pose/actual"), "json", &no_meta)?;
    let desired = w.add_channel(pose, &topic("pose/desired"), "json", &no_meta)?;
    let path_actual = w.add_channel(poses, &topic("path/actual"), "json", &no_meta)?;
    let path_desired = w.add_channel(poses, &topic("path/desired"), "json", &no_meta)?;
    let path_demo = w.add_channel(poses, &topic("path/demonstrated"), "json", &no_meta)?;
    let tf = w.add_channel(transforms, &topic("tf"), "json", &no_meta)?;
    let arm = w.add_channel(scene_update, &topic("scene"), "json", &no_meta)?;
    // The URDF the frames are named after, for Foxglove's URDF layer (prefix `<robot>/`).
    w.attach(&mcap::Attachment {
        log_time: rec.samples.first().map_or(0, log_time),
        create_time: rec.samples.first().map_or(0, log_time),
        name: "lwr4plus.urdf".into(),
        media_type: "application/xml".into(),
        data: std::borrow::Cow::Borrowed(sim::URDF.as_bytes()),
    })?;
    let mut sequence = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, channel: u16, time: u64, data: &[u8]| {
        sequence += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence,
                log_time: time,
                publish_time: time,
            },
            data,
        )
    };
    if let Some(first) = rec.samples.first() {
        let time = log_time(first);
        put(
            &mut w,
            arm,
            time,
            scene::arm(robot, time).to_string().as_bytes(),
        )?;
    }
    for s in &rec.samples {
        let time = log_time(s);
        put(&mut w, state, time, &serde_json::to_vec(s)?)?;
        let q_d = s.orientation_d.or(s.orientation);
        for (channel, p, q) in [(actual, s.p, s.orientation), (desired, s.p_d, q_d)] {
            let msg = scene::pose_in_frame(robot, time, p, q);
            put(&mut w, channel, time, msg.to_string().as_bytes())?;
        }
        if let Some(q) = &s.q {
            let msg = scene::frame_transforms(robot, time, q);
            put(&mut w, tf, time, msg.to_string().as_bytes())?;
        }
        put(
            &mut w,
            arm,
            time,
            scene::force(robot, time, s).to_string().as_bytes(),
        )?;
    }
    if let Some(last) = rec.samples.last() {
        let time = log_time(last);
        // Paths at 100 Hz: enough for a smooth line, small enough for a 3D panel.
        let path = |points: &mut dyn Iterator<Item = [f64; 3]>| {
            scene::poses_in_frame(robot, time, points.step_by(10)).to_string()
        };
        let moving: Vec<&StateSample> = rec.movement().collect();
        let a = path(&mut moving.iter().map(|s| s.p));
        put(&mut w, path_actual, time, a.as_bytes())?;
        let d = path(&mut moving.iter().map(|s| s.p_d));
        put(&mut w, path_desired, time, d.as_bytes())?;
        if let Some(m) = model.filter(|m| m.tau_s() <= MAX_DRAWN_ROLLOUT_S) {
            let rollout = m.rollout(0.001, m.tau_s());
            let demo = path(&mut rollout.iter().map(|(_, p)| [p.x, p.y, p.z]));
            put(&mut w, path_demo, time, demo.as_bytes())?;
        }
    }
    let mut meta = BTreeMap::new();
    meta.insert("bridge".to_string(), rec.bridge.clone());
    meta.insert("cycle".to_string(), rec.cycle.to_string());
    meta.insert("kind".to_string(), rec.kind.to_string());
    meta.insert("robot".to_string(), robot.to_string());
    meta.insert("complete".to_string(), rec.complete.to_string());
    meta.insert("dropped".to_string(), rec.dropped.to_string());
    if let Some(fp) = rec.model {
        meta.insert("model".to_string(), fp.to_string());
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "phri.run".into(),
        metadata: meta,
    })?;
    w.finish()?;
    let mut inner = w.into_inner();
    inner.flush()?;
    let file = inner.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    Ok(())
}

/// `samples` of `robot` as an MCAP file in ROS 2's encoding (profile `ros2`, `ros2msg`
/// schemas, `cdr` messages): the topics the ROS 2 face publishes live
/// ([`crate::ros2`]), each sample's messages at its log time, and `robot_description` (the
/// URDF) once at the start, so that rosbag2, Foxglove and PlotJuggler open it as a ROS 2
/// recording. zstd chunks.
pub fn ros2_mcap(robot: &RobotId, samples: &[StateSample]) -> anyhow::Result<Vec<u8>> {
    use contract::ros2;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("ros2")
        .library("phri-server")
        .create(std::io::Cursor::new(Vec::new()))?;
    let ns = ros2::namespace(robot);
    let mut schemas = BTreeMap::new();
    let mut channels = BTreeMap::new();
    for (topic, (t, _)) in ros2::topics() {
        let schema = match schemas.get(t.name) {
            Some(id) => *id,
            None => {
                let id = w.add_schema(t.name, "ros2msg", ros2::ros2msg_schema(&t).as_bytes())?;
                schemas.insert(t.name, id);
                id
            }
        };
        let channel = w.add_channel(schema, &format!("{ns}/{topic}"), "cdr", &BTreeMap::new())?;
        channels.insert(topic, channel);
    }
    let mut sequence = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, topic: &str, time: u64, data: &[u8]| {
        sequence += 1;
        let channel_id = *channels
            .get(topic)
            .ok_or_else(|| anyhow::anyhow!("no channel {topic}"))?;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time: time,
                publish_time: time,
            },
            data,
        )?;
        anyhow::Ok(())
    };
    if let Some(first) = samples.first() {
        put(
            &mut w,
            "robot_description",
            log_time(first),
            &ros2::string(sim::URDF),
        )?;
    }
    let names = crate::ros2::joint_names();
    let joints: Vec<&str> = names.iter().map(String::as_str).collect();
    for s in samples {
        let time = log_time(s);
        for (topic, data) in crate::ros2::messages(robot.as_str(), s, &joints) {
            put(&mut w, topic, time, &data)?;
        }
    }
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

/// Reads the state samples back from a run's MCAP file.
pub fn read_states(path: &Path) -> anyhow::Result<Vec<StateSample>> {
    let bytes = std::fs::read(path)?;
    let mut out = Vec::new();
    for message in mcap::MessageStream::new(&bytes)? {
        let message = message?;
        // `/phri/<robot>/state`; `/phri/state` in files written before the robot was in the
        // topic.
        if contract::recording::is_state_topic(&message.channel.topic) {
            out.push(serde_json::from_slice(&message.data)?);
        }
    }
    Ok(out)
}

/// The runs directory under the data directory.
pub fn runs_dir(data_dir: &Path) -> PathBuf {
    data_dir.join("runs")
}

/// The MCAP file name of a run.
pub fn file_name(robot: &str, bridge: &str, cycle: u64) -> String {
    let safe = |s: &str| {
        s.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect::<String>()
    };
    format!("{}-{}-{cycle:06}.mcap", safe(robot), safe(bridge))
}

/// The trace as CSV: `seq`, `mode` and the simulator's columns
/// ([`contract::TRACE_COLUMNS`], `fh` and `mh` being the force and moment estimates here);
/// time since the run's first sample. The orientation's cells are empty where the robot
/// reported none (the one value a trace point leaves NaN).
pub fn trace_csv(samples: &[StateSample]) -> String {
    let mut out = format!("seq,mode,{}\n", contract::TRACE_COLUMNS.join(","));
    let t0 = samples.first().map_or(0.0, |s| s.t);
    for s in samples {
        let mut row = vec![s.seq.to_string(), s.mode.as_str().to_string()];
        row.extend(
            contract::TracePoint::from_sample(s, t0)
                .values()
                .iter()
                .map(|v| {
                    if v.is_nan() {
                        String::new()
                    } else {
                        v.to_string()
                    }
                }),
        );
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}
