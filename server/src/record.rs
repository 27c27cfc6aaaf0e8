//! Runs: a bridge's recording, its summary figures, and its MCAP file.
//!
//! The MCAP file holds every sample on `/phri/state` (JSON, with a JSON Schema), the actual and
//! desired poses on `/phri/pose/actual` and `/phri/pose/desired` as `foxglove.PoseInFrame`,
//! and once, at the end, the whole paths on `/phri/path/actual`, `/phri/path/desired` and
//! (when the run's model is known) `/phri/path/demonstrated` as `foxglove.PosesInFrame`, so
//! Foxglove's 3D panel draws the three paths. zstd chunks, with summary and indexes. A file
//! is written under a temporary name, synced and renamed: it exists whole or not at all.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use control::{Demonstration, DmpModel};

use crate::db::RunSummary;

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

    fn demonstration(&self) -> Result<Demonstration, control::DemoError> {
        let (t, p): (Vec<f64>, Vec<[f64; 3]>) = self.movement().map(|s| (s.t, s.p)).unzip();
        Demonstration::new(t, p)
    }
}

/// The JSON Schema of `/phri/state` messages, generated from the contract.
pub fn state_schema() -> serde_json::Value {
    contract::schema::inline_schema::<StateSample>("phri.State")
}

fn time_json(ns: u64) -> serde_json::Value {
    serde_json::json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose_json(p: [f64; 3]) -> serde_json::Value {
    serde_json::json!({
        "position": {"x": p[0], "y": p[1], "z": p[2]},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    })
}

const TIME_SCHEMA: &str = r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;

fn pose_schema() -> String {
    r#"{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#.to_string()
}

/// Foxglove's `foxglove.PoseInFrame` as JSON Schema.
fn pose_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME_SCHEMA},"frame_id":{{"type":"string"}},"pose":{}}}}}"#,
        pose_schema()
    )
}

/// Foxglove's `foxglove.PosesInFrame` as JSON Schema.
fn poses_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME_SCHEMA},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{}}}}}}}"#,
        pose_schema()
    )
}

/// The frame every pose is in.
pub const FRAME: &str = "base";

/// A sample's log time: its wall clock, or its bridge time when that is unknown.
fn log_time(s: &StateSample) -> u64 {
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
    let pose = w.add_schema(
        "foxglove.PoseInFrame",
        "jsonschema",
        pose_in_frame_schema().as_bytes(),
    )?;
    let poses = w.add_schema(
        "foxglove.PosesInFrame",
        "jsonschema",
        poses_in_frame_schema().as_bytes(),
    )?;
    let state = w.add_channel(state_schema, "/phri/state", "json", &no_meta)?;
    let actual = w.add_channel(pose, "/phri/pose/actual", "json", &no_meta)?;
    let desired = w.add_channel(pose, "/phri/pose/desired", "json", &no_meta)?;
    let path_actual = w.add_channel(poses, "/phri/path/actual", "json", &no_meta)?;
    let path_desired = w.add_channel(poses, "/phri/path/desired", "json", &no_meta)?;
    let path_demo = w.add_channel(poses, "/phri/path/demonstrated", "json", &no_meta)?;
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
    for s in &rec.samples {
        let time = log_time(s);
        put(&mut w, state, time, &serde_json::to_vec(s)?)?;
        for (channel, p) in [(actual, s.p), (desired, s.p_d)] {
            let msg = serde_json::json!({"timestamp": time_json(time), "frame_id": FRAME, "pose": pose_json(p)});
            put(&mut w, channel, time, msg.to_string().as_bytes())?;
        }
    }
    if let Some(last) = rec.samples.last() {
        let time = log_time(last);
        // Paths at 100 Hz: enough for a smooth line, small enough for a 3D panel.
        let path = |points: &mut dyn Iterator<Item = [f64; 3]>| {
            let poses: Vec<_> = points.step_by(10).map(pose_json).collect();
            serde_json::json!({"timestamp": time_json(time), "frame_id": FRAME, "poses": poses})
                .to_string()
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

/// Reads the state samples back from a run's MCAP file.
pub fn read_states(path: &Path) -> anyhow::Result<Vec<StateSample>> {
    let bytes = std::fs::read(path)?;
    let mut out = Vec::new();
    for message in mcap::MessageStream::new(&bytes)? {
        let message = message?;
        if message.channel.topic == "/phri/state" {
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
/// ([`contract::TRACE_COLUMNS`], `fh` being the force estimate here); time since the run's
/// first sample.
pub fn trace_csv(samples: &[StateSample]) -> String {
    let mut out = format!("seq,mode,{}\n", contract::TRACE_COLUMNS.join(","));
    let t0 = samples.first().map_or(0.0, |s| s.t);
    for s in samples {
        let mut row = vec![s.seq.to_string(), s.mode.as_str().to_string()];
        row.extend(
            contract::TracePoint::from_sample(s, t0)
                .values()
                .iter()
                .map(f64::to_string),
        );
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}
