//! The run's JSONL log (`train.jsonl`): one object per pretraining or
//! training step, flushed as it is written.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::error::{Result, io};

/// Appends JSON lines to a run's log.
#[derive(Debug)]
pub struct RunLog {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
}

impl RunLog {
    /// Opens `path` afresh, keeping the lines of an earlier log for which
    /// `keep` holds (on resume: the steps the checkpoint holds).
    pub fn open(path: &Path, keep: impl Fn(&Value) -> bool) -> Result<Self> {
        let old = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(io(path)(e)),
        };
        let mut kept = String::new();
        for l in old
            .lines()
            .filter(|l| serde_json::from_str::<Value>(l).is_ok_and(|v| keep(&v)))
        {
            kept.push_str(l);
            kept.push('\n');
        }
        // The kept lines replace the old log whole or not at all: a full
        // disk here leaves the old log as it was.
        forefly_metrics::write_atomic(path, kept.as_bytes()).map_err(io(path))?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io(path))?;
        let file = std::io::BufWriter::new(file);
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Keeps only the lines for which `keep` holds (a phase run again drops
    /// its earlier lines first), the file replaced whole.
    pub fn retain(&mut self, keep: impl Fn(&Value) -> bool) -> Result<()> {
        self.file.flush().map_err(io(&self.path))?;
        *self = Self::open(&self.path, keep)?;
        Ok(())
    }

    /// Its file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `v` as one line and flushes.
    pub fn write(&mut self, v: &Value) -> Result<()> {
        writeln!(self.file, "{v}")
            .and_then(|()| self.file.flush())
            .map_err(io(&self.path))
    }
}
