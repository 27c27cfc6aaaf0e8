//! The bridge's finished recordings: the last few in memory for anyone to read, and every
//! one on disk until the server acknowledges it (`cmd/acknowledge`), so neither a restart of
//! the bridge nor an outage of the server loses a run.
//!
//! One file per recording, `<dir>/<cycle>.json`, the bytes `cycles/<n>` answers, written to
//! a temporary name, synced and renamed. The disk holds at most `keep` recordings and
//! `max_bytes`; beyond that the oldest is deleted (and counted). Cycle numbers continue
//! across restarts from the highest one on disk, so `(robot, cycle)` names one recording.
//! No Zenoh here: `zenoh_io` answers the queries with what this returns.

use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use contract::{CycleRef, Recording, RecordingEntry};

/// How many finished recordings stay in memory, acknowledged or not.
pub const IN_MEMORY: usize = 8;

/// Why the store could not keep, give or let go of a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A file of the store could not be written, read or removed.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// `cycles/index` asked for as one recording.
    #[error("the index is not a recording")]
    Index,
    /// No recording of that cycle is kept.
    #[error(
        "no recording of cycle {0} (the last {IN_MEMORY} are kept, and those the server has not acknowledged)"
    )]
    NoCycle(u64),
    /// `latest` with no recording at all.
    #[error("no recording yet")]
    NoneYet,
    /// Known, but neither in memory nor on disk any more.
    #[error("cycle {0}: no longer kept")]
    NoLongerKept(u64),
    /// An acknowledgement of a recording the store does not know.
    #[error("no recording of cycle {cycle} by bridge {bridge} is kept here")]
    Unknown {
        /// The bridge the acknowledgement named.
        bridge: String,
        /// The cycle it named.
        cycle: u64,
    },
}

/// Where and how much to keep on disk (`[recordings]` of the bridge's configuration).
#[derive(Debug, Clone, PartialEq)]
pub struct StoreConfig {
    /// The robot's directory (`recordings.dir`/`<robot>`); `None`: memory only.
    pub dir: Option<PathBuf>,
    /// Most recordings awaiting acknowledgement on disk.
    pub keep: usize,
    /// Most bytes of them.
    pub max_bytes: u64,
    /// Fault injection (`recordings.inject_write_delay_ms`, default 0): every write of a
    /// recording to disk takes this much longer, as on a slow or saturated disk, to test that
    /// nothing on the command path waits for storage (docs/safety.md).
    pub write_delay: std::time::Duration,
}

/// One recording the store knows.
#[derive(Debug)]
struct Stored {
    entry: RecordingEntry,
    /// The JSON, while among the last [`IN_MEMORY`].
    json: Option<Arc<[u8]>>,
    /// The file and its size, until acknowledged.
    file: Option<(PathBuf, u64)>,
}

/// The recordings, oldest first.
#[derive(Debug)]
pub struct RecordingStore {
    config: StoreConfig,
    entries: VecDeque<Stored>,
    /// Recordings deleted unacknowledged to stay within the bounds, since the start.
    pub discarded: u64,
}

/// What went wrong opening the directory.
#[derive(Debug, thiserror::Error)]
#[error("recordings.dir {path}: {source}")]
pub struct StoreError {
    /// The directory or file.
    pub path: String,
    /// Why.
    pub source: std::io::Error,
}

impl RecordingStore {
    /// Opens (creates) the directory and takes in the recordings a previous process left
    /// unacknowledged. Files that do not parse are renamed `*.bad` and reported, not loaded.
    pub fn open(config: StoreConfig) -> Result<(Self, Vec<String>), StoreError> {
        let mut store = Self {
            config,
            entries: VecDeque::new(),
            discarded: 0,
        };
        let mut warnings = Vec::new();
        let Some(dir) = store.config.dir.clone() else {
            return Ok((store, warnings));
        };
        let err = |path: &Path, source| StoreError {
            path: path.display().to_string(),
            source,
        };
        std::fs::create_dir_all(&dir).map_err(|e| err(&dir, e))?;
        let mut found: Vec<(u64, PathBuf)> = Vec::new();
        for entry in std::fs::read_dir(&dir).map_err(|e| err(&dir, e))?.flatten() {
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().to_string();
            if name.ends_with(".tmp") {
                // A write that never finished: never acknowledged, never announced whole.
                let _ = std::fs::remove_file(&path);
                continue;
            }
            if let Some(n) = name
                .strip_suffix(".json")
                .and_then(|n| n.parse::<u64>().ok())
            {
                found.push((n, path));
            }
        }
        found.sort();
        for (n, path) in found {
            let loaded = std::fs::read(&path)
                .map_err(|e| e.to_string())
                .and_then(|bytes| {
                    let r: Recording = serde_json::from_slice(&bytes).map_err(|e| e.to_string())?;
                    Ok((r, bytes.len() as u64))
                });
            match loaded {
                Ok((r, size)) if r.cycle == n => store.entries.push_back(Stored {
                    entry: entry_of(&r, false),
                    json: None,
                    file: Some((path, size)),
                }),
                Ok((r, _)) => {
                    warnings.push(format!(
                        "{}: holds cycle {}, not {n}; set aside as .bad",
                        path.display(),
                        r.cycle
                    ));
                    let _ = std::fs::rename(&path, path.with_extension("bad"));
                }
                Err(e) => {
                    warnings.push(format!("{}: {e}; set aside as .bad", path.display()));
                    let _ = std::fs::rename(&path, path.with_extension("bad"));
                }
            }
        }
        Ok((store, warnings))
    }

    /// The highest cycle number known (0 for none): the next one is above it.
    pub fn last_cycle(&self) -> u64 {
        self.entries.back().map_or(0, |s| s.entry.cycle)
    }

    /// Keeps a finished recording: its JSON in memory, and on disk until acknowledged. An
    /// error writing the file is returned; the recording is kept in memory all the same.
    pub fn add(&mut self, rec: &Recording, json: Vec<u8>) -> Result<(), RecordingError> {
        let json: Arc<[u8]> = Arc::from(json);
        let mut result = Ok(());
        let file = match &self.config.dir {
            Some(dir) => {
                let path = dir.join(format!("{}.json", rec.cycle));
                if !self.config.write_delay.is_zero() {
                    std::thread::sleep(self.config.write_delay);
                }
                match write_synced(&path, &json) {
                    Ok(()) => Some((path, json.len() as u64)),
                    Err(source) => {
                        result = Err(RecordingError::Io { path, source });
                        None
                    }
                }
            }
            None => None,
        };
        self.entries.push_back(Stored {
            entry: entry_of(rec, false),
            json: Some(json),
            file,
        });
        self.trim();
        result
    }

    /// Drops what exceeds the bounds: memory beyond the last [`IN_MEMORY`], disk beyond
    /// `keep` and `max_bytes` (oldest first), and entries left with neither.
    fn trim(&mut self) {
        let n = self.entries.len();
        for (i, s) in self.entries.iter_mut().enumerate() {
            if i + IN_MEMORY < n {
                s.json = None;
            }
        }
        loop {
            let on_disk: Vec<usize> = (0..self.entries.len())
                .filter(|&i| self.entries[i].file.is_some())
                .collect();
            let bytes: u64 = on_disk
                .iter()
                .filter_map(|&i| self.entries[i].file.as_ref().map(|f| f.1))
                .sum();
            let over = on_disk.len() > self.config.keep
                || (bytes > self.config.max_bytes && on_disk.len() > 1);
            let Some(&oldest) = on_disk.first() else {
                break;
            };
            if !over {
                break;
            }
            if let Some((path, _)) = self.entries[oldest].file.take() {
                let _ = std::fs::remove_file(path);
                self.discarded += 1;
            }
        }
        self.entries
            .retain(|s| s.json.is_some() || s.file.is_some());
    }

    /// Every recording known, oldest first.
    pub fn index(&self) -> Vec<RecordingEntry> {
        self.entries.iter().map(|s| s.entry.clone()).collect()
    }

    /// The JSON of one recording, from memory or from its file.
    pub fn get(&self, which: CycleRef) -> Result<Arc<[u8]>, RecordingError> {
        let s = match which {
            CycleRef::Index => return Err(RecordingError::Index),
            CycleRef::Latest => self.entries.back(),
            CycleRef::Number(n) => self.entries.iter().find(|s| s.entry.cycle == n),
        };
        let Some(s) = s else {
            return Err(match which {
                CycleRef::Number(n) => RecordingError::NoCycle(n),
                _ => RecordingError::NoneYet,
            });
        };
        if let Some(j) = &s.json {
            return Ok(j.clone());
        }
        match &s.file {
            Some((path, _)) => {
                std::fs::read(path)
                    .map(Arc::from)
                    .map_err(|source| RecordingError::Io {
                        path: path.clone(),
                        source,
                    })
            }
            None => Err(RecordingError::NoLongerKept(s.entry.cycle)),
        }
    }

    /// The server stored `(bridge, cycle)`: its file goes. `Ok(false)` for one already
    /// acknowledged; an error for one the store does not know.
    pub fn acknowledge(&mut self, bridge: &str, cycle: u64) -> Result<bool, RecordingError> {
        let Some(s) = self
            .entries
            .iter_mut()
            .find(|s| s.entry.cycle == cycle && s.entry.bridge == bridge)
        else {
            return Err(RecordingError::Unknown {
                bridge: bridge.to_string(),
                cycle,
            });
        };
        let first = !s.entry.acknowledged;
        s.entry.acknowledged = true;
        if let Some((path, _)) = s.file.take() {
            std::fs::remove_file(&path).map_err(|source| RecordingError::Io { path, source })?;
        }
        self.trim();
        Ok(first)
    }

    /// Recordings on disk awaiting acknowledgement.
    pub fn pending(&self) -> usize {
        self.entries.iter().filter(|s| s.file.is_some()).count()
    }
}

fn entry_of(r: &Recording, acknowledged: bool) -> RecordingEntry {
    RecordingEntry {
        bridge: r.bridge.clone(),
        cycle: r.cycle,
        kind: r.kind,
        complete: r.complete,
        samples: r.samples.len(),
        acknowledged,
    }
}

/// Writes `bytes` to `path` through `path.tmp`, synced before the rename, and the directory
/// after it: once this returns, a power cut keeps the whole file or nothing.
fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("json.tmp");
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        if let Some(dir) = path.parent() {
            std::fs::File::open(dir)?.sync_all()?;
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use contract::RecordingKind;

    fn rec(bridge: &str, cycle: u64, samples: usize) -> Recording {
        Recording {
            bridge: bridge.into(),
            cycle,
            kind: RecordingKind::Cycle,
            complete: true,
            dropped: 0,
            model: None,
            samples: vec![contract::Sample::default(); samples],
        }
    }

    fn add(s: &mut RecordingStore, r: &Recording) {
        s.add(r, serde_json::to_vec(r).unwrap()).unwrap();
    }

    fn config(dir: &Path) -> StoreConfig {
        StoreConfig {
            dir: Some(dir.to_path_buf()),
            keep: 4,
            max_bytes: 1 << 30,
            write_delay: std::time::Duration::ZERO,
        }
    }

    #[test]
    fn unacknowledged_recordings_survive_a_restart_and_numbering_continues() {
        let dir = tempfile::tempdir().unwrap();
        let (mut s, w) = RecordingStore::open(config(dir.path())).unwrap();
        assert!(w.is_empty() && s.last_cycle() == 0);
        for n in 1..=3 {
            add(&mut s, &rec("old", n, 5));
        }
        assert!(s.acknowledge("old", 2).unwrap());
        assert!(!s.acknowledge("old", 2).unwrap(), "twice is not an error");
        let e = s.acknowledge("other", 1).unwrap_err();
        assert!(
            matches!(&e, RecordingError::Unknown { bridge, cycle: 1 } if bridge == "other"),
            "another process's cycle 1: {e:?}"
        );
        assert_eq!(
            e.to_string(),
            "no recording of cycle 1 by bridge other is kept here"
        );
        drop(s);
        // A half-written file of a crash and a corrupt one.
        std::fs::write(dir.path().join("4.json.tmp"), b"{").unwrap();
        std::fs::write(dir.path().join("9.json"), b"not json").unwrap();
        let (s, w) = RecordingStore::open(config(dir.path())).unwrap();
        let cycles: Vec<u64> = s.index().iter().map(|e| e.cycle).collect();
        assert_eq!(cycles, [1, 3], "the acknowledged one is gone from disk");
        assert_eq!(s.last_cycle(), 3);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(dir.path().join("9.bad").exists() && !dir.path().join("4.json.tmp").exists());
        let back: Recording = serde_json::from_slice(&s.get(CycleRef::Number(3)).unwrap()).unwrap();
        assert_eq!(back, rec("old", 3, 5), "read back from disk, whole");
    }

    #[test]
    fn the_disk_is_bounded_oldest_first_and_memory_keeps_the_last_ones() {
        let dir = tempfile::tempdir().unwrap();
        let (mut s, _) = RecordingStore::open(config(dir.path())).unwrap();
        for n in 1..=12 {
            add(&mut s, &rec("b", n, 2));
        }
        assert_eq!(s.pending(), 4, "keep = 4 on disk");
        assert_eq!(s.discarded, 8);
        let files = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(files, 4);
        // In memory: the last 8, readable though the disk no longer has 5..8.
        let cycles: Vec<u64> = s.index().iter().map(|e| e.cycle).collect();
        assert_eq!(cycles, (5..=12).collect::<Vec<_>>());
        assert!(s.get(CycleRef::Number(5)).is_ok());
        let e = s.get(CycleRef::Number(4)).unwrap_err();
        assert!(matches!(e, RecordingError::NoCycle(4)), "{e:?}");
        assert!(
            e.to_string()
                .starts_with("no recording of cycle 4 (the last 8 are kept")
        );
        assert!(matches!(s.get(CycleRef::Index), Err(RecordingError::Index)));

        let mut small = config(dir.path());
        small.max_bytes = 1;
        small.dir = Some(dir.path().join("small"));
        let (mut s, _) = RecordingStore::open(small).unwrap();
        add(&mut s, &rec("b", 1, 2));
        add(&mut s, &rec("b", 2, 2));
        assert_eq!(s.pending(), 1, "over max_bytes: only the newest stays");
    }

    #[test]
    fn memory_only_without_a_directory() {
        let (mut s, _) = RecordingStore::open(StoreConfig {
            dir: None,
            keep: 4,
            max_bytes: 1 << 30,
            write_delay: std::time::Duration::ZERO,
        })
        .unwrap();
        for n in 1..=10 {
            add(&mut s, &rec("b", n, 1));
        }
        assert_eq!(s.index().len(), IN_MEMORY);
        assert_eq!(s.pending(), 0);
    }
}
