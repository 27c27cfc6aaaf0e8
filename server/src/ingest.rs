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
    Command, CycleRef, Event, Recording, RecordingIndex, RecordingKind, RobotId, Topic,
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
}

/// Stores the runs the robots announce, and catches up with what a robot kept while the
/// server was away. Runs until the channel closes.
pub async fn run_ingest(state: AppState, mut rx: mpsc::UnboundedReceiver<Ingest>) {
    while let Some(job) = rx.recv().await {
        match job {
            Ingest::Recording { robot, cycle } => {
                if let Err(e) = ingest_cycle(&state, &robot, None, cycle).await {
                    tracing::error!(%robot, cycle, "run not stored: {e}");
                }
            }
            Ingest::CatchUp { robot } => {
                let Some(index) = kept(&state, &robot).await else {
                    tracing::warn!(%robot, "the robot did not say which cycles it kept: nothing caught up");
                    continue;
                };
                for entry in &index.cycles {
                    if let Err(e) =
                        ingest_cycle(&state, &robot, Some(&index.bridge), entry.cycle).await
                    {
                        tracing::error!(%robot, cycle = entry.cycle, "run not stored: {e}");
                    }
                }
            }
        }
    }
}

/// What the robot keeps. A robot that just appeared may still be opening its queryables:
/// it is asked a few times.
async fn kept(state: &AppState, robot: &RobotId) -> Option<RecordingIndex> {
    for attempt in 0..3 {
        if attempt > 0 {
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
        let answer = state
            .robots
            .query(robot, Topic::Cycles(CycleRef::Index), None)
            .await;
        if let Some(index) = answer.ok().and_then(|t| serde_json::from_str(&t).ok()) {
            return Some(index);
        }
    }
    None
}

async fn ingest_cycle(
    state: &AppState,
    robot: &RobotId,
    bridge: Option<&str>,
    cycle: u64,
) -> Result<(), IngestError> {
    if let Some(b) = bridge {
        let (s, r, b) = (state.clone(), robot.clone(), b.to_string());
        if tokio::task::spawn_blocking(move || s.db.has_run(r.as_str(), &b, cycle)).await?? {
            return Ok(());
        }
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
    let (s, r) = (state.clone(), robot.clone());
    let Some((run, intervened)) =
        tokio::task::spawn_blocking(move || store_run(&s, &r, &rec)).await??
    else {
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
    let model_id = match rec.kind {
        RecordingKind::Cycle => state.db.robot_model(robot)?,
        RecordingKind::Teach => None,
    };
    let model = model_id
        .and_then(|id| state.db.model(id).ok().flatten())
        .and_then(|(_, json)| DmpModel::from_json(&json).ok());
    let file = record::file_name(robot, &rec.bridge, rec.cycle);
    record::write_mcap(&state.runs_dir.join(&file), rec, model.as_ref())
        .map_err(IngestError::Mcap)?;
    let run = state.db.insert_run(&crate::db::NewRun {
        robot,
        bridge: &rec.bridge,
        cycle: rec.cycle,
        kind: rec.kind,
        model_id,
        summary: &summary,
        mcap: &file,
    })?;
    Ok(run.map(|r| (r, summary.intervened)))
}
