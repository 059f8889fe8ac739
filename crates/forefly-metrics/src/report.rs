//! Aggregation over split groups and difficulty subsets, as in the paper's
//! Tables 1-2: mean NE (metres), SR/OSR/SPL (percent) and the count `n` for
//! Full/Easy/Hard of `all`, `seen`, `unseen_map`, `unseen_object` and
//! `unseen` (the last two together).

use std::fmt::Write as _;

use serde_json::{Map, Value, json};

use crate::episode::{Episode, Split};
use crate::error::Result;
use crate::metric::{EpisodeMetric, standard_metrics};
use crate::protocol::{Difficulty, Outcome, Protocol};

/// A set of splits reported together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Group {
    /// Every episode.
    All,
    /// `seen` only.
    Seen,
    /// `unseen_map` only.
    UnseenMap,
    /// `unseen_object` only.
    UnseenObject,
    /// `unseen_map` and `unseen_object`.
    Unseen,
}

impl Group {
    /// Every group, in report order.
    pub const ALL: [Group; 5] = [
        Group::All,
        Group::Seen,
        Group::UnseenMap,
        Group::UnseenObject,
        Group::Unseen,
    ];

    /// The key used in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Group::All => "all",
            Group::Seen => "seen",
            Group::UnseenMap => "unseen_map",
            Group::UnseenObject => "unseen_object",
            Group::Unseen => "unseen",
        }
    }

    /// Whether episodes of `split` belong to this group.
    pub fn contains(self, split: Split) -> bool {
        match self {
            Group::All => true,
            Group::Seen => split == Split::Seen,
            Group::UnseenMap => split == Split::UnseenMap,
            Group::UnseenObject => split == Split::UnseenObject,
            Group::Unseen => split != Split::Seen,
        }
    }
}

/// Full, Easy or Hard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Subset {
    /// Every episode of the group.
    Full,
    /// Ground-truth path `<= hard_from_m`.
    Easy,
    /// Ground-truth path `> hard_from_m`.
    Hard,
}

impl Subset {
    /// Every subset, in table order.
    pub const ALL: [Subset; 3] = [Subset::Full, Subset::Easy, Subset::Hard];

    /// The key used in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Subset::Full => "full",
            Subset::Easy => "easy",
            Subset::Hard => "hard",
        }
    }

    fn contains(self, d: Difficulty) -> bool {
        match self {
            Subset::Full => true,
            Subset::Easy => d == Difficulty::Easy,
            Subset::Hard => d == Difficulty::Hard,
        }
    }
}

/// Streaming evaluation: add episodes one at a time, then build the report.
pub struct Evaluation {
    protocol: Protocol,
    metrics: Vec<Box<dyn EpisodeMetric>>,
    /// `[group][subset]`: count and per-metric sums.
    sums: Vec<[(usize, Vec<f64>); 3]>,
}

impl Evaluation {
    /// An evaluation with the paper's four metrics.
    pub fn new(protocol: Protocol) -> Result<Self> {
        Self::with_metrics(protocol, standard_metrics())
    }

    /// An evaluation with any metrics, reported in the given order.
    pub fn with_metrics(protocol: Protocol, metrics: Vec<Box<dyn EpisodeMetric>>) -> Result<Self> {
        protocol.validate()?;
        let zero = || (0usize, vec![0.0; metrics.len()]);
        let sums = Group::ALL
            .iter()
            .map(|_| [zero(), zero(), zero()])
            .collect();
        Ok(Self {
            protocol,
            metrics,
            sums,
        })
    }

    /// Scores one episode and adds it to every group and subset it belongs to.
    pub fn add(&mut self, episode: &Episode) -> Result<Outcome> {
        let outcome = self.protocol.evaluate(episode)?;
        let scores: Vec<f64> = self.metrics.iter().map(|m| m.score(&outcome)).collect();
        for (g, group) in Group::ALL.iter().enumerate() {
            if !group.contains(episode.split) {
                continue;
            }
            for (s, subset) in Subset::ALL.iter().enumerate() {
                if subset.contains(outcome.difficulty) {
                    let (n, sums) = &mut self.sums[g][s];
                    *n += 1;
                    for (acc, v) in sums.iter_mut().zip(&scores) {
                        *acc += v;
                    }
                }
            }
        }
        Ok(outcome)
    }

    /// The aggregated report.
    pub fn report(&self) -> Report {
        let columns = self.metrics.iter().map(|m| (m.key(), m.label())).collect();
        let cells = self
            .sums
            .iter()
            .map(|row| {
                row.iter()
                    .map(|(n, sums)| Summary {
                        n: *n,
                        values: if *n == 0 {
                            Vec::new()
                        } else {
                            sums.iter()
                                .zip(&self.metrics)
                                .map(|(s, m)| s / *n as f64 * m.scale())
                                .collect()
                        },
                    })
                    .collect()
            })
            .collect();
        Report { columns, cells }
    }
}

/// Aggregates of one subset: the episode count and one value per metric
/// (none when `n = 0`).
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Episodes in the subset.
    pub n: usize,
    /// Metric values in report column order; empty when `n = 0`.
    pub values: Vec<f64>,
}

/// The aggregated metrics of every group and subset.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// `(key, label)` of each metric column.
    columns: Vec<(&'static str, &'static str)>,
    /// `[group][subset]`.
    cells: Vec<Vec<Summary>>,
}

impl Report {
    /// The summary of one group and subset.
    pub fn get(&self, group: Group, subset: Subset) -> &Summary {
        let g = Group::ALL.iter().position(|&x| x == group).unwrap_or(0);
        let s = Subset::ALL.iter().position(|&x| x == subset).unwrap_or(0);
        &self.cells[g][s]
    }

    /// The value of metric `key` in one group and subset (`None` if `n = 0`
    /// or no such metric).
    pub fn value(&self, group: Group, subset: Subset, key: &str) -> Option<f64> {
        let i = self.columns.iter().position(|(k, _)| *k == key)?;
        self.get(group, subset).values.get(i).copied()
    }

    /// `{"<group>": {"full": {"n", "ne", "sr", "osr", "spl"}, "easy": ..., "hard": ...}}`;
    /// an empty subset is `{"n": 0}`.
    pub fn to_json(&self) -> Value {
        let mut out = Map::new();
        for (g, group) in Group::ALL.iter().enumerate() {
            let mut subsets = Map::new();
            for (s, subset) in Subset::ALL.iter().enumerate() {
                let cell = &self.cells[g][s];
                let mut m = Map::new();
                m.insert("n".into(), json!(cell.n));
                for ((key, _), v) in self.columns.iter().zip(&cell.values) {
                    m.insert((*key).into(), json!(v));
                }
                subsets.insert(subset.as_str().into(), Value::Object(m));
            }
            out.insert(group.as_str().into(), Value::Object(subsets));
        }
        Value::Object(out)
    }

    /// A Markdown table shaped like the paper's Table 1: one row per group,
    /// `n` and the metrics for Full, Easy and Hard; `–` for empty subsets.
    pub fn to_markdown(&self) -> String {
        let mut s = String::from("| Split |");
        for subset in ["Full", "Easy", "Hard"] {
            let _ = write!(s, " {subset} n |");
            for (_, label) in &self.columns {
                let _ = write!(s, " {subset} {label} |");
            }
        }
        s.push_str("\n|---|");
        for _ in 0..3 * (self.columns.len() + 1) {
            s.push_str("---:|");
        }
        s.push('\n');
        for (g, group) in Group::ALL.iter().enumerate() {
            let _ = write!(s, "| {} |", group.as_str());
            for cell in &self.cells[g] {
                let _ = write!(s, " {} |", cell.n);
                if cell.n == 0 {
                    for _ in &self.columns {
                        s.push_str(" – |");
                    }
                } else {
                    for v in &cell.values {
                        let _ = write!(s, " {v:.2} |");
                    }
                }
            }
            s.push('\n');
        }
        s
    }
}
