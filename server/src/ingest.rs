//! The ingest of runs: each recording a robot announces (`recording_ready` on `events`) is
//! fetched from its bridge (`cycles/<n>`), written to MCAP and stored as a run; a robot
//! that appears is asked what it kept (`cycles/index`) so nothing recorded while the server
//! was away is lost. With `robots.auto_retrain`, a cycle the person changed is learned as
//! the next cycle's model and loaded onto the robot.
//!
//! Zenoh -> [`Robots`](crate::robots::Robots) (the announcement) -> [`run_ingest`] -> the
//! bridge's recording -> [`crate::record`] (MCAP) -> [`crate::db`] (the row).

use std::sync::atomic::Ordering;
use std::time::Duration;

use contract::{
    AcknowledgeRequest, Command, CycleRef, Event, Recording, RecordingIndex, RecordingKind,
    RobotId, Topic,
};
use control::DmpModel;
use tokio::sync::mpsc;

use crate::api::{AppState, TrainRequest, retrain_run};
use crate::db::{RunInfo, RunSummary};
use crate::record::{self, RecordingExt};
use crate::robots::{CommandError, Ingest};

/// How long a bridge may take to hand over one recording (up to 5 minutes at 1 kHz).
const FETCH_TIMEOUT: Duration = Duration::from_secs(10);

/// Why a run was not stored.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The bridge did not hand the recording over.
    #[error("fetching {topic}: {source}")]
    Fetch {
        /// What was asked.
        topic: String,
        /// Why it failed.
        source: CommandError,
    },
    /// The bridge's answer is not a recording of the contract.
    #[error("the bridge's recording is malformed: {0}")]
    Decode(#[from] serde_json::Error),
    /// SQLite failed.
    #[error("database: {0}")]
    Db(#[from] rusqlite::Error),
    /// The MCAP file could not be written (nothing was stored).
    #[error("mcap: {0}")]
    Mcap(anyhow::Error),
    /// The blocking storage task died.
    #[error("storage task: {0}")]
    Task(#[from] tokio::task::JoinError),
    /// The bridge answered another recording than the one asked for.
    #[error("asked for recording {asked}, the bridge answered {got}")]
    Mismatch {
        /// bridge/cycle asked.
        asked: String,
        /// bridge/cycle answered.
        got: String,
    },
}

/// Jobs the ingest queue holds; beyond, announcements are dropped and the periodic
/// catch-up finds their recordings (the bridges keep them until acknowledged).
pub const QUEUE: usize = 256;

/// How often every live robot is asked what it keeps that is not stored yet: what a full
/// queue, a failed write (a full disk) or a lost announcement left behind is stored then.
pub const CATCH_UP_EVERY: Duration = Duration::from_secs(10);

/// Stores the runs the robots announce, catches up with what a robot kept while the server
/// was away, and every [`CATCH_UP_EVERY`] with every live robot. Runs until the channel
/// closes.
pub async fn run_ingest(state: AppState, mut rx: mpsc::Receiver<Ingest>) {
    let mut sweep = tokio::time::interval(CATCH_UP_EVERY);
    sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    sweep.tick().await;
    loop {
        tokio::select! {
            job = rx.recv() => match job {
                None => return,
                Some(Ingest::Recording { robot, bridge, cycle }) => {
                    if let Err(e) = ingest_cycle(&state, &robot, &bridge, cycle).await {
                        tracing::error!(%robot, cycle, "run not stored: {e}");
                    }
                }
                Some(Ingest::CatchUp { robot }) => catch_up(&state, &robot).await,
            },
            _ = sweep.tick() => {
                for robot in state.robots.alive_ids() {
                    catch_up(&state, &robot).await;
                }
            }
        }
    }
}

/// Stores every recording `robot` keeps that is not stored yet, and acknowledges those that
/// are.
async fn catch_up(state: &AppState, robot: &RobotId) {
    let Some(index) = kept(state, robot).await else {
        tracing::warn!(%robot, "the robot did not say which cycles it kept: nothing caught up");
        return;
    };
    for entry in &index.cycles {
        if let Err(e) = ingest_cycle(state, robot, &entry.bridge, entry.cycle).await {
            tracing::error!(%robot, cycle = entry.cycle, "run not stored: {e}");
        }
    }
}

/// What the robot keeps. A robot that just appeared may still be opening its queryables:
/// [`crate::robots::Robots::query`] asks again until its timeout while none answers.
async fn kept(state: &AppState, robot: &RobotId) -> Option<RecordingIndex> {
    let answer = state
        .robots
        .query(robot, Topic::Cycles(CycleRef::Index), None)
        .await;
    answer.ok().and_then(|t| serde_json::from_str(&t).ok())
}

/// Tells the bridge that `(bridge, cycle)` is stored: it may delete its copy on disk.
async fn acknowledge(state: &AppState, robot: &RobotId, bridge: &str, cycle: u64) {
    let body = serde_json::to_string(&AcknowledgeRequest {
        bridge: bridge.to_string(),
        cycle,
    })
    .unwrap_or_default();
    if let Err(e) = state
        .robots
        .query(robot, Topic::Command(Command::Acknowledge), Some(body))
        .await
    {
        // It keeps the recording and offers it again; the next catch-up acknowledges it.
        tracing::warn!(%robot, cycle, "acknowledgement not delivered: {e}");
    }
}

async fn ingest_cycle(
    state: &AppState,
    robot: &RobotId,
    bridge: &str,
    cycle: u64,
) -> Result<(), IngestError> {
    let (s, r, b) = (state.clone(), robot.clone(), bridge.to_string());
    if tokio::task::spawn_blocking(move || s.db.has_run(r.as_str(), &b, cycle)).await?? {
        acknowledge(state, robot, bridge, cycle).await;
        return Ok(());
    }
    let topic = Topic::Cycles(CycleRef::Number(cycle));
    let text = state
        .robots
        .query_with(robot, topic, None, FETCH_TIMEOUT)
        .await
        .map_err(|source| IngestError::Fetch {
            topic: robot.key(topic).to_string(),
            source,
        })?;
    let rec: Recording = serde_json::from_str(&text)?;
    if rec.bridge != bridge || rec.cycle != cycle {
        return Err(IngestError::Mismatch {
            asked: format!("{bridge}/{cycle}"),
            got: format!("{}/{}", rec.bridge, rec.cycle),
        });
    }
    let (s, r) = (state.clone(), robot.clone());
    let stored = tokio::task::spawn_blocking(move || store_run(&s, &r, &rec)).await??;
    acknowledge(state, robot, bridge, cycle).await;
    let Some((run, intervened)) = stored else {
        return Ok(());
    };
    state.robots.announce(
        robot,
        &Event::RunStored {
            run_id: run.id,
            cycle: run.cycle,
            kind: run.kind,
        },
    );
    if intervened && run.kind == RecordingKind::Cycle && state.auto_retrain.load(Ordering::Relaxed)
    {
        retrain_and_load(state, robot, run.id).await;
    }
    Ok(())
}

/// Trains the next model from run `run_id` and loads it for the robot's next cycle (the
/// bridge swaps it in only between cycles).
async fn retrain_and_load(state: &AppState, robot: &RobotId, run_id: i64) {
    let s = state.clone();
    let model = match tokio::task::spawn_blocking(move || {
        retrain_run(
            &s,
            run_id,
            &TrainRequest::default(),
            &std::sync::atomic::AtomicBool::new(false),
        )
    })
    .await
    {
        Ok(Ok(model)) => model,
        Ok(Err(e)) => return eprintln!("phri-server: auto-retrain from run {run_id}: {e}"),
        Err(e) => return eprintln!("phri-server: auto-retrain from run {run_id}: {e}"),
    };
    state.robots.announce(
        robot,
        &Event::ModelRetrained {
            run_id,
            model_id: model.id,
            version: model.version,
        },
    );
    let s = state.clone();
    let json = tokio::task::spawn_blocking(move || s.db.model(model.id))
        .await
        .ok()
        .and_then(Result::ok)
        .flatten()
        .map(|(_, j)| j);
    if let Some(json) = json
        && state
            .robots
            .query(robot, Topic::Command(Command::Model), Some(json))
            .await
            .is_ok()
    {
        let (s, r) = (state.clone(), robot.clone());
        let _ =
            tokio::task::spawn_blocking(move || s.db.set_robot_model(r.as_str(), model.id)).await;
    }
}

/// Writes the MCAP file, then the row. `None` if the run was stored before.
fn store_run(
    state: &AppState,
    robot: &RobotId,
    rec: &Recording,
) -> Result<Option<(RunInfo, bool)>, IngestError> {
    let robot = robot.as_str();
    if state.db.has_run(robot, &rec.bridge, rec.cycle)? {
        return Ok(None);
    }
    let summary: RunSummary = rec.summary();
    // The model the bridge says it ran (at the cycle's start), found among those stored: not
    // whatever the server last sent, which a catch-up or an auto-retrain may have replaced.
    let found = match (rec.kind, rec.model) {
        (RecordingKind::Cycle, Some(fp)) => state.db.model_by_fingerprint(fp)?,
        _ => None,
    };
    let model_id = found.as_ref().map(|(id, _)| *id);
    let model = found.and_then(|(_, json)| DmpModel::from_json(&json).ok());
    let file = record::write_mcap_unique(
        &state.runs_dir,
        &record::file_name(robot, &rec.bridge, rec.cycle),
        robot,
        rec,
        model.as_ref(),
    )
    .map_err(IngestError::Mcap)?;
    let run = state
        .db
        .insert_run(&new_run(robot, rec, model_id, &summary, &file));
    if !matches!(run, Ok(Some(_))) {
        // Stored meanwhile by another job, or not stored at all: no file without its row.
        let _ = std::fs::remove_file(state.runs_dir.join(&file));
    }
    Ok(run?.map(|r| (r, summary.intervened)))
}

/// The row of `rec`'s run, its file being `file`.
fn new_run<'a>(
    robot: &'a str,
    rec: &'a Recording,
    model_id: Option<i64>,
    summary: &'a RunSummary,
    file: &'a str,
) -> crate::db::NewRun<'a> {
    crate::db::NewRun {
        robot,
        bridge: &rec.bridge,
        cycle: rec.cycle,
        kind: rec.kind,
        model_id,
        summary,
        mcap: file,
    }
}

/// What [`reconcile`] did with one file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reconciled {
    /// A run's row was missing (a crash between the file and the row): inserted.
    Stored {
        /// The file.
        file: String,
        /// The new run's id.
        run_id: i64,
    },
    /// The run was stored under another file: this copy was removed.
    Duplicate {
        /// The file.
        file: String,
    },
    /// Unreadable or without its metadata: renamed `*.orphan`, kept for a person to look at.
    SetAside {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
}

/// Matches the runs directory with the database at start: every MCAP file no run points at
/// becomes a run (from its metadata and samples), or goes if the run is stored elsewhere,
/// or is set aside if it cannot be read. Nothing is lost and no row points nowhere.
pub fn reconcile(state: &AppState) -> Result<Vec<Reconciled>, IngestError> {
    let known = state.db.run_files()?;
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir(&state.runs_dir) else {
        return Ok(out);
    };
    let mut files: Vec<String> = dir
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".mcap") && !known.contains(n))
        .collect();
    files.sort();
    for file in files {
        let path = state.runs_dir.join(&file);
        match orphan_run(&path) {
            Ok((robot, rec)) => {
                if state.db.has_run(&robot, &rec.bridge, rec.cycle)? {
                    let _ = std::fs::remove_file(&path);
                    out.push(Reconciled::Duplicate { file });
                    continue;
                }
                let summary = rec.summary();
                let model_id = match rec.model {
                    Some(fp) => state.db.model_by_fingerprint(fp)?.map(|(id, _)| id),
                    None => None,
                };
                if let Some(run) = state
                    .db
                    .insert_run(&new_run(&robot, &rec, model_id, &summary, &file))?
                {
                    out.push(Reconciled::Stored {
                        file,
                        run_id: run.id,
                    });
                }
            }
            Err(e) => {
                let _ = std::fs::rename(&path, path.with_extension("orphan"));
                out.push(Reconciled::SetAside {
                    file,
                    reason: e.to_string(),
                });
            }
        }
    }
    Ok(out)
}

/// The robot and the recording an MCAP file holds, from its metadata and samples.
fn orphan_run(path: &std::path::Path) -> anyhow::Result<(String, Recording)> {
    let meta = record::read_metadata(path)?;
    let get = |k: &str| {
        meta.get(k)
            .cloned()
            .ok_or_else(|| anyhow::anyhow!("metadata without `{k}`"))
    };
    let robot = RobotId::new(&get("robot")?)
        .map_err(|e| anyhow::anyhow!("metadata robot: {e}"))?
        .to_string();
    let model = match meta.get("model") {
        Some(m) => Some(serde_json::from_value(serde_json::Value::String(
            m.clone(),
        ))?),
        None => None,
    };
    let rec = Recording {
        bridge: get("bridge")?,
        cycle: get("cycle")?.parse()?,
        kind: get("kind")?.parse().map_err(|e| anyhow::anyhow!("{e}"))?,
        complete: meta.get("complete").is_some_and(|c| c == "true"),
        dropped: meta
            .get("dropped")
            .and_then(|d| d.parse().ok())
            .unwrap_or(0),
        model,
        samples: record::read_states(path)?,
    };
    Ok((robot, rec))
}
