//! Metrics as types: each turns an episode's [`Outcome`] into a number, and a
//! report averages it over a subset. A new metric is one type implementing
//! [`EpisodeMetric`].

use crate::protocol::{EndState, Outcome};

/// A per-episode metric averaged over a subset of episodes.
pub trait EpisodeMetric: Send + Sync {
    /// Key in JSON reports, e.g. `"sr"`.
    fn key(&self) -> &'static str;
    /// Column label in tables, e.g. `"SR↑"`.
    fn label(&self) -> &'static str;
    /// Factor applied to the mean (100 for percentages, 1 for metres).
    fn scale(&self) -> f64 {
        1.0
    }
    /// The episode's value before averaging.
    fn score(&self, outcome: &Outcome) -> f64;
}

/// Mean navigation error, metres.
#[derive(Debug, Clone, Copy, Default)]
pub struct NavigationError;

/// Success rate, percent.
#[derive(Debug, Clone, Copy, Default)]
pub struct SuccessRate;

/// Oracle success rate, percent.
#[derive(Debug, Clone, Copy, Default)]
pub struct OracleSuccessRate;

/// Success weighted by path length, percent.
#[derive(Debug, Clone, Copy, Default)]
pub struct Spl;

impl EpisodeMetric for NavigationError {
    fn key(&self) -> &'static str {
        "ne"
    }
    fn label(&self) -> &'static str {
        "NE↓"
    }
    fn score(&self, o: &Outcome) -> f64 {
        o.ne_m
    }
}

impl EpisodeMetric for SuccessRate {
    fn key(&self) -> &'static str {
        "sr"
    }
    fn label(&self) -> &'static str {
        "SR↑"
    }
    fn scale(&self) -> f64 {
        100.0
    }
    fn score(&self, o: &Outcome) -> f64 {
        f64::from(u8::from(o.success))
    }
}

impl EpisodeMetric for OracleSuccessRate {
    fn key(&self) -> &'static str {
        "osr"
    }
    fn label(&self) -> &'static str {
        "OSR↑"
    }
    fn scale(&self) -> f64 {
        100.0
    }
    fn score(&self, o: &Outcome) -> f64 {
        f64::from(u8::from(o.oracle_success))
    }
}

impl EpisodeMetric for Spl {
    fn key(&self) -> &'static str {
        "spl"
    }
    fn label(&self) -> &'static str {
        "SPL↑"
    }
    fn scale(&self) -> f64 {
        100.0
    }
    fn score(&self, o: &Outcome) -> f64 {
        o.spl
    }
}

/// The paper's four metrics, in table order: NE, SR, OSR, SPL.
pub fn standard_metrics() -> Vec<Box<dyn EpisodeMetric>> {
    vec![
        Box::new(NavigationError),
        Box::new(SuccessRate),
        Box::new(OracleSuccessRate),
        Box::new(Spl),
    ]
}

/// The share of episodes that ended in one [`EndState`], percent: the
/// outcome breakdown of a policy ([`outcome_metrics`]).
#[derive(Debug, Clone, Copy)]
pub struct EndRate(pub EndState);

impl EpisodeMetric for EndRate {
    fn key(&self) -> &'static str {
        self.0.as_str()
    }
    fn label(&self) -> &'static str {
        match self.0 {
            EndState::Success => "success",
            EndState::StoppedFar => "stopped far",
            EndState::Collided => "collided",
            EndState::TimedOut => "timed out",
        }
    }
    fn scale(&self) -> f64 {
        100.0
    }
    fn score(&self, o: &Outcome) -> f64 {
        f64::from(u8::from(o.end == self.0))
    }
}

/// How episodes ended: one [`EndRate`] per [`EndState`] (they sum to 100 %).
pub fn outcome_metrics() -> Vec<Box<dyn EpisodeMetric>> {
    EndState::ALL
        .into_iter()
        .map(|s| Box::new(EndRate(s)) as Box<dyn EpisodeMetric>)
        .collect()
}
