//! SQLite storage: demonstrations, models, runs and which model each robot was given. One
//! file in the data directory, WAL journal, full synchronous commits, foreign keys on,
//! migrations by `PRAGMA user_version`. Every write is one transaction.

use contract::RecordingKind;
use std::path::Path;
use std::sync::Mutex;

use control::Demonstration;
use rusqlite::{Connection, OptionalExtension, params};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The migrations, in order; `user_version` is how many have run.
const MIGRATIONS: &[&str] = &[r#"
CREATE TABLE demonstrations (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    created_at TEXT NOT NULL,
    source TEXT NOT NULL CHECK (source IN ('upload', 'run', 'teach')),
    run_id INTEGER REFERENCES runs(id),
    samples INTEGER NOT NULL,
    duration REAL NOT NULL,
    data TEXT NOT NULL
);
CREATE TABLE models (
    id INTEGER PRIMARY KEY,
    version INTEGER NOT NULL,
    parent_id INTEGER REFERENCES models(id),
    created_at TEXT NOT NULL,
    demonstration_id INTEGER REFERENCES demonstrations(id),
    run_id INTEGER REFERENCES runs(id),
    options TEXT NOT NULL,
    tau_s REAL NOT NULL,
    kernels INTEGER NOT NULL,
    rms_error REAL,
    model TEXT NOT NULL
);
CREATE TABLE runs (
    id INTEGER PRIMARY KEY,
    robot TEXT NOT NULL,
    bridge TEXT NOT NULL,
    cycle INTEGER NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('cycle', 'teach')),
    model_id INTEGER REFERENCES models(id),
    created_at TEXT NOT NULL,
    summary TEXT NOT NULL,
    mcap TEXT NOT NULL,
    UNIQUE (robot, bridge, cycle)
);
CREATE TABLE robot_models (
    robot TEXT PRIMARY KEY,
    model_id INTEGER NOT NULL REFERENCES models(id),
    loaded_at TEXT NOT NULL
);
"#];

/// A stored demonstration, without its samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DemonstrationInfo {
    /// Its id.
    pub id: i64,
    /// A name for people.
    pub name: String,
    /// When it was stored (UTC, RFC 3339).
    pub created_at: String,
    /// `upload`, `run` (a cycle's executed trajectory) or `teach` (a teach session).
    pub source: String,
    /// The run it was made from, if any.
    pub run_id: Option<i64>,
    /// Number of samples.
    pub samples: usize,
    /// Last minus first time, s.
    pub duration: f64,
}

/// A stored model, without its DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelInfo {
    /// Its id.
    pub id: i64,
    /// 1 for a model trained from a demonstration; the parent's version + 1 for one
    /// retrained from a run of the parent.
    pub version: i64,
    /// The model whose run this one was retrained from.
    pub parent_id: Option<i64>,
    /// When it was trained (UTC, RFC 3339).
    pub created_at: String,
    /// The demonstration it was trained from.
    pub demonstration_id: Option<i64>,
    /// The run it was retrained from.
    pub run_id: Option<i64>,
    /// The training options (kernels, gains, smoothing window).
    #[schema(value_type = Object)]
    pub options: serde_json::Value,
    /// The demonstration's duration, the DMP's tau_s, s.
    pub tau_s: f64,
    /// Number of kernels N.
    pub kernels: usize,
    /// RMS distance between the rollout and the demonstration, m.
    pub rms_error: Option<f64>,
}

/// Summary figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
pub struct RunSummary {
    /// Samples recorded.
    pub samples: usize,
    /// Periods missing from the recording (`seq` jumps).
    pub gaps: u64,
    /// Samples the bridge could not keep.
    pub dropped: u64,
    /// Whether the cycle ran to its end.
    pub complete: bool,
    /// Duration of the cycle, s.
    pub duration: f64,
    /// tau at the end, s.
    pub final_tau: f64,
    /// Smallest added stiffness k, N/m.
    pub min_k: f64,
    /// Largest |f_ext|, N.
    pub peak_force: f64,
    /// Smallest tank energy, J.
    pub tank_min: f64,
    /// Largest tank energy, J.
    pub tank_max: f64,
    /// Whether the user intervened: the conditioned force of eq. (14) left its dead band
    /// during the movement.
    pub intervened: bool,
}

/// A stored run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RunInfo {
    /// Its id.
    pub id: i64,
    /// The robot.
    pub robot: String,
    /// The bridge process (Zenoh session id) that ran it.
    pub bridge: String,
    /// The bridge's cycle number.
    pub cycle: u64,
    /// `cycle` or `teach`.
    pub kind: RecordingKind,
    /// The model it executed, when the server loaded it.
    pub model_id: Option<i64>,
    /// When it was stored (UTC, RFC 3339).
    pub created_at: String,
    /// Its figures.
    #[serde(flatten)]
    pub summary: RunSummary,
}

/// A new model to store.
pub struct NewModel<'a> {
    /// Parent for a retrained model.
    pub parent_id: Option<i64>,
    /// Source demonstration.
    pub demonstration_id: Option<i64>,
    /// Source run.
    pub run_id: Option<i64>,
    /// Training options as JSON.
    pub options: serde_json::Value,
    /// The model.
    pub model: &'a control::DmpModel,
}

/// A new run to store.
pub struct NewRun<'a> {
    /// The robot.
    pub robot: &'a str,
    /// The bridge process.
    pub bridge: &'a str,
    /// Its cycle number.
    pub cycle: u64,
    /// `cycle` or `teach`.
    pub kind: RecordingKind,
    /// The model executed.
    pub model_id: Option<i64>,
    /// Its figures.
    pub summary: &'a RunSummary,
    /// The MCAP file name in the runs directory.
    pub mcap: &'a str,
}

/// The database.
pub struct Db {
    conn: Mutex<Connection>,
}

fn now() -> String {
    rfc3339(std::time::SystemTime::now())
}

/// UTC RFC 3339 with milliseconds.
pub fn rfc3339(t: std::time::SystemTime) -> String {
    let d = t.duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    let secs = d.as_secs() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        d.subsec_millis()
    )
}

#[derive(Serialize, Deserialize)]
struct Samples {
    t: Vec<f64>,
    p: Vec<[f64; 3]>,
    /// Unit quaternions `[w, x, y, z]`, one per time, when the demonstration has an
    /// orientation (absent in rows written before orientations were stored).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    q: Option<Vec<[f64; 4]>>,
}

/// `demo`'s quaternions as `[w, x, y, z]`, if it has an orientation.
pub fn quaternions(demo: &Demonstration) -> Option<Vec<[f64; 4]>> {
    demo.orientations()
        .map(|q| q.iter().map(|q| [q.w, q.i, q.j, q.k]).collect())
}

impl Db {
    /// Opens (creating) the database file and runs the migrations it lacks.
    pub fn open(path: &Path) -> rusqlite::Result<Self> {
        let conn = Connection::open(path)?;
        Self::init(conn)
    }

    /// An in-memory database (tests).
    pub fn in_memory() -> rusqlite::Result<Self> {
        Self::init(Connection::open_in_memory()?)
    }

    fn init(mut conn: Connection) -> rusqlite::Result<Self> {
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.pragma_update(None, "foreign_keys", "ON")?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
        for (i, sql) in MIGRATIONS.iter().enumerate().skip(version as usize) {
            let tx = conn.transaction()?;
            tx.execute_batch(sql)?;
            tx.pragma_update(None, "user_version", (i + 1) as i64)?;
            tx.commit()?;
        }
        Ok(Self {
            conn: Mutex::new(conn),
        })
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Stores a validated demonstration.
    pub fn insert_demonstration(
        &self,
        name: &str,
        source: &str,
        run_id: Option<i64>,
        demo: &Demonstration,
    ) -> rusqlite::Result<DemonstrationInfo> {
        let data = serde_json::to_string(&Samples {
            t: demo.times().to_vec(),
            p: demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect(),
            q: quaternions(demo),
        })
        .map_err(|e| rusqlite::Error::ToSqlConversionFailure(Box::new(e)))?;
        let created_at = now();
        let conn = self.conn();
        conn.execute(
            "INSERT INTO demonstrations (name, created_at, source, run_id, samples, duration, data)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![
                name,
                created_at,
                source,
                run_id,
                demo.len() as i64,
                demo.duration(),
                data
            ],
        )?;
        Ok(DemonstrationInfo {
            id: conn.last_insert_rowid(),
            name: name.to_string(),
            created_at,
            source: source.to_string(),
            run_id,
            samples: demo.len(),
            duration: demo.duration(),
        })
    }

    fn demo_info(r: &rusqlite::Row<'_>) -> rusqlite::Result<DemonstrationInfo> {
        Ok(DemonstrationInfo {
            id: r.get(0)?,
            name: r.get(1)?,
            created_at: r.get(2)?,
            source: r.get(3)?,
            run_id: r.get(4)?,
            samples: r.get::<_, i64>(5)? as usize,
            duration: r.get(6)?,
        })
    }

    /// Every demonstration, oldest first.
    pub fn demonstrations(&self) -> rusqlite::Result<Vec<DemonstrationInfo>> {
        let conn = self.conn();
        let mut st = conn.prepare(
            "SELECT id, name, created_at, source, run_id, samples, duration FROM demonstrations ORDER BY id",
        )?;
        st.query_map([], Self::demo_info)?.collect()
    }

    /// One demonstration with its samples.
    pub fn demonstration(
        &self,
        id: i64,
    ) -> rusqlite::Result<Option<(DemonstrationInfo, Demonstration)>> {
        let conn = self.conn();
        let row = conn
            .query_row(
                "SELECT id, name, created_at, source, run_id, samples, duration, data FROM demonstrations WHERE id = ?1",
                [id],
                |r| Ok((Self::demo_info(r)?, r.get::<_, String>(7)?)),
            )
            .optional()?;
        let Some((info, data)) = row else {
            return Ok(None);
        };
        let s: Samples = serde_json::from_str(&data).map_err(|e| {
            rusqlite::Error::FromSqlConversionFailure(7, rusqlite::types::Type::Text, Box::new(e))
        })?;
        let demo = match s.q {
            Some(q) => Demonstration::with_orientation(s.t, s.p, q),
            None => Demonstration::new(s.t, s.p),
        }
        .map_err(|e| {
            rusqlite::Error::FromSqlConversionFailure(7, rusqlite::types::Type::Text, Box::new(e))
        })?;
        Ok(Some((info, demo)))
    }

    /// Deletes a demonstration no model was trained from. `Ok(Err(models))` names the models
    /// that still refer to it; `Ok(Ok(false))` means there was none with this id.
    pub fn delete_demonstration(&self, id: i64) -> rusqlite::Result<Result<bool, Vec<i64>>> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        let users: Vec<i64> = tx
            .prepare("SELECT id FROM models WHERE demonstration_id = ?1 ORDER BY id")?
            .query_map([id], |r| r.get(0))?
            .collect::<rusqlite::Result<_>>()?;
        if !users.is_empty() {
            return Ok(Err(users));
        }
        let n = tx.execute("DELETE FROM demonstrations WHERE id = ?1", [id])?;
        tx.commit()?;
        Ok(Ok(n > 0))
    }

    /// Stores a model; its version follows its parent's.
    pub fn insert_model(&self, m: &NewModel<'_>) -> rusqlite::Result<ModelInfo> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        let version: i64 = match m.parent_id {
            Some(p) => tx
                .query_row("SELECT version FROM models WHERE id = ?1", [p], |r| {
                    r.get::<_, i64>(0)
                })
                .optional()?
                .map_or(1, |v| v + 1),
            None => 1,
        };
        let created_at = now();
        let options = m.options.to_string();
        tx.execute(
            "INSERT INTO models (version, parent_id, created_at, demonstration_id, run_id, options, tau_s, kernels, rms_error, model)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
            params![
                version,
                m.parent_id,
                created_at,
                m.demonstration_id,
                m.run_id,
                options,
                m.model.tau_s(),
                m.model.weights().len() as i64,
                m.model.training().rms_error,
                m.model.to_json()
            ],
        )?;
        let id = tx.last_insert_rowid();
        tx.commit()?;
        Ok(ModelInfo {
            id,
            version,
            parent_id: m.parent_id,
            created_at,
            demonstration_id: m.demonstration_id,
            run_id: m.run_id,
            options: m.options.clone(),
            tau_s: m.model.tau_s(),
            kernels: m.model.weights().len(),
            rms_error: Some(m.model.training().rms_error),
        })
    }

    fn model_info(r: &rusqlite::Row<'_>) -> rusqlite::Result<ModelInfo> {
        let options: String = r.get(6)?;
        Ok(ModelInfo {
            id: r.get(0)?,
            version: r.get(1)?,
            parent_id: r.get(2)?,
            created_at: r.get(3)?,
            demonstration_id: r.get(4)?,
            run_id: r.get(5)?,
            options: serde_json::from_str(&options).unwrap_or(serde_json::Value::Null),
            tau_s: r.get(7)?,
            kernels: r.get::<_, i64>(8)? as usize,
            rms_error: r.get(9)?,
        })
    }

    const MODEL_COLUMNS: &'static str = "id, version, parent_id, created_at, demonstration_id, run_id, options, tau_s, kernels, rms_error";

    /// Every model, oldest first.
    pub fn models(&self) -> rusqlite::Result<Vec<ModelInfo>> {
        let conn = self.conn();
        let mut st = conn.prepare(&format!(
            "SELECT {} FROM models ORDER BY id",
            Self::MODEL_COLUMNS
        ))?;
        st.query_map([], Self::model_info)?.collect()
    }

    /// One model with its DMP JSON.
    pub fn model(&self, id: i64) -> rusqlite::Result<Option<(ModelInfo, String)>> {
        let conn = self.conn();
        conn.query_row(
            &format!(
                "SELECT {}, model FROM models WHERE id = ?1",
                Self::MODEL_COLUMNS
            ),
            [id],
            |r| Ok((Self::model_info(r)?, r.get::<_, String>(10)?)),
        )
        .optional()
    }

    /// Remembers that `robot` was given `model_id`.
    pub fn set_robot_model(&self, robot: &str, model_id: i64) -> rusqlite::Result<()> {
        self.conn().execute(
            "INSERT INTO robot_models (robot, model_id, loaded_at) VALUES (?1, ?2, ?3)
             ON CONFLICT (robot) DO UPDATE SET model_id = excluded.model_id, loaded_at = excluded.loaded_at",
            params![robot, model_id, now()],
        )?;
        Ok(())
    }

    /// The model last given to `robot`.
    pub fn robot_model(&self, robot: &str) -> rusqlite::Result<Option<i64>> {
        self.conn()
            .query_row(
                "SELECT model_id FROM robot_models WHERE robot = ?1",
                [robot],
                |r| r.get(0),
            )
            .optional()
    }

    /// The stored model whose JSON has fingerprint `fp` (the newest, should two be equal),
    /// with its JSON.
    pub fn model_by_fingerprint(
        &self,
        fp: contract::ModelFingerprint,
    ) -> rusqlite::Result<Option<(i64, String)>> {
        let conn = self.conn();
        let mut stmt = conn.prepare("SELECT id, model FROM models ORDER BY id DESC")?;
        let rows = stmt.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?)))?;
        for row in rows {
            let (id, json) = row?;
            if fingerprint_of_stored(&json) == Some(fp) {
                return Ok(Some((id, json)));
            }
        }
        Ok(None)
    }

    /// The MCAP file names every run points at.
    pub fn run_files(&self) -> rusqlite::Result<std::collections::HashSet<String>> {
        let conn = self.conn();
        let mut stmt = conn.prepare("SELECT mcap FROM runs")?;
        let rows = stmt.query_map([], |r| r.get::<_, String>(0))?;
        rows.collect()
    }

    /// Whether a run of this bridge's cycle is stored.
    pub fn has_run(&self, robot: &str, bridge: &str, cycle: u64) -> rusqlite::Result<bool> {
        Ok(self
            .conn()
            .query_row(
                "SELECT 1 FROM runs WHERE robot = ?1 AND bridge = ?2 AND cycle = ?3",
                params![robot, bridge, cycle as i64],
                |_| Ok(()),
            )
            .optional()?
            .is_some())
    }

    /// Stores a run whose MCAP file is already in place. `None` if this cycle was stored
    /// before.
    pub fn insert_run(&self, run: &NewRun<'_>) -> rusqlite::Result<Option<RunInfo>> {
        let created_at = now();
        let conn = self.conn();
        let n = conn.execute(
            "INSERT OR IGNORE INTO runs (robot, bridge, cycle, kind, model_id, created_at, summary, mcap)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            params![
                run.robot,
                run.bridge,
                run.cycle as i64,
                run.kind.as_str(),
                run.model_id,
                created_at,
                serde_json::to_string(run.summary).unwrap_or_default(),
                run.mcap
            ],
        )?;
        if n == 0 {
            return Ok(None);
        }
        Ok(Some(RunInfo {
            id: conn.last_insert_rowid(),
            robot: run.robot.to_string(),
            bridge: run.bridge.to_string(),
            cycle: run.cycle,
            kind: run.kind,
            model_id: run.model_id,
            created_at,
            summary: run.summary.clone(),
        }))
    }

    fn run_info(r: &rusqlite::Row<'_>) -> rusqlite::Result<(RunInfo, String)> {
        let summary: String = r.get(7)?;
        Ok((
            RunInfo {
                id: r.get(0)?,
                robot: r.get(1)?,
                bridge: r.get(2)?,
                cycle: r.get::<_, i64>(3)? as u64,
                kind: {
                    let kind: String = r.get(4)?;
                    // The table's CHECK admits only the two kinds.
                    kind.parse().map_err(|e: contract::UnknownName| {
                        rusqlite::Error::FromSqlConversionFailure(
                            4,
                            rusqlite::types::Type::Text,
                            Box::new(e),
                        )
                    })?
                },
                model_id: r.get(5)?,
                created_at: r.get(6)?,
                summary: serde_json::from_str(&summary).unwrap_or_default(),
            },
            r.get(8)?,
        ))
    }

    /// Every run, oldest first.
    pub fn runs(&self) -> rusqlite::Result<Vec<RunInfo>> {
        let conn = self.conn();
        let mut st = conn.prepare(
            "SELECT id, robot, bridge, cycle, kind, model_id, created_at, summary, mcap FROM runs ORDER BY id",
        )?;
        st.query_map([], Self::run_info)?
            .map(|r| r.map(|(info, _)| info))
            .collect()
    }

    /// One run and the name of its MCAP file (relative to the runs directory).
    pub fn run(&self, id: i64) -> rusqlite::Result<Option<(RunInfo, String)>> {
        self.conn()
            .query_row(
                "SELECT id, robot, bridge, cycle, kind, model_id, created_at, summary, mcap FROM runs WHERE id = ?1",
                [id],
                Self::run_info,
            )
            .optional()
    }
}

/// The fingerprint the bridge reports for a model it was sent as `json`: of the model as it
/// parses and re-writes it (`ModelFingerprint`). Not of the stored text itself: parsing
/// normalises an orientation's goal quaternion, which can move its last digit, so a stored
/// model with an orientation could otherwise go unrecognised (a run without its model).
/// `None` if the text is no longer a valid model.
fn fingerprint_of_stored(json: &str) -> Option<contract::ModelFingerprint> {
    control::DmpModel::from_json(json)
        .ok()
        .map(|m| contract::ModelFingerprint::of_json(&m.to_json()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_of_known_instants() {
        let t = |s: u64, ms: u64| {
            std::time::UNIX_EPOCH + std::time::Duration::from_millis(s * 1000 + ms)
        };
        assert_eq!(rfc3339(t(0, 0)), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339(t(951_782_400, 5)), "2000-02-29T00:00:00.005Z");
        assert_eq!(rfc3339(t(1_796_908_245, 0)), "2026-12-10T13:10:45.000Z");
    }

    #[test]
    fn a_model_is_found_by_the_fingerprint_of_what_the_bridge_rewrites_not_of_its_text() {
        let dir = tempfile::tempdir().unwrap();
        let db = Db::open(&dir.path().join("db.sqlite3")).unwrap();
        let t: Vec<f64> = (0..400).map(|i| f64::from(i) * 0.005).collect();
        let p = t.iter().map(|s| [0.4 + 0.05 * s, 0.0, 0.5]).collect();
        let q = t.iter().map(|s| {
            let a = 0.2 * s;
            [a.cos(), 0.0, 0.0, a.sin()]
        });
        let demo = control::Demonstration::with_orientation(t.clone(), p, q.collect()).unwrap();
        let model = control::train(&demo, &control::TrainOptions::default()).unwrap();
        let stored = db
            .insert_model(&NewModel {
                parent_id: None,
                demonstration_id: None,
                run_id: None,
                options: serde_json::json!({}),
                model: &model,
            })
            .unwrap();
        // A goal within the parser's 1e-6 of unit norm but not normalised: the text as a
        // trainer's rounding can leave it, exaggerated. The bridge normalises it on parsing.
        let (_, text) = db.model(stored.id).unwrap().unwrap();
        let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
        value["orientation"]["goal"] = serde_json::json!([1.0000004, 0.0, 0.0, 0.0]);
        let text = serde_json::to_string(&value).unwrap();
        db.conn()
            .execute(
                "UPDATE models SET model = ?1 WHERE id = ?2",
                params![text, stored.id],
            )
            .unwrap();
        let bridge = control::DmpModel::from_json(&text).unwrap().to_json();
        assert_ne!(bridge, text, "the bridge rewrites the goal");
        let fp = contract::ModelFingerprint::of_json(&bridge);
        let found = db.model_by_fingerprint(fp).unwrap();
        assert_eq!(found.map(|(id, _)| id), Some(stored.id));
        assert_eq!(
            db.model_by_fingerprint(contract::ModelFingerprint(0x0123_4567_89ab_cdef))
                .unwrap(),
            None
        );
    }

    #[test]
    fn migrations_run_once_and_reopen() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("db.sqlite3");
        {
            let db = Db::open(&path).unwrap();
            let demo =
                Demonstration::new((0..40).map(f64::from).collect(), vec![[0.0, 0.0, 0.5]; 40])
                    .unwrap();
            db.insert_demonstration("a", "upload", None, &demo).unwrap();
        }
        let db = Db::open(&path).unwrap();
        assert_eq!(db.demonstrations().unwrap().len(), 1);
        let v: i64 = db
            .conn()
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .unwrap();
        assert_eq!(v as usize, MIGRATIONS.len());
    }
}
