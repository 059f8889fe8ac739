//! The phases of a run, in the order they run.

use serde::{Deserialize, Serialize};

/// One phase of a run (Sec. 3.4's two stages, then the DAgger rounds).
/// Ordered as they run: `Pretrain < Stage1 < Stage2 < Dagger(1) < Dagger(2)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Phase {
    /// `ψ` pretrained on the renders' free labels.
    Pretrain,
    /// Stage 1: the MLP action head.
    Stage1,
    /// Stage 2: the configured head (FGAR by default).
    Stage2,
    /// DAgger round `r` (1-based).
    Dagger(usize),
}

impl Phase {
    /// The training phases of a run with `dagger_rounds` rounds, in order.
    pub fn training(dagger_rounds: usize) -> Vec<Phase> {
        let mut out = vec![Phase::Stage1, Phase::Stage2];
        out.extend((1..=dagger_rounds).map(Phase::Dagger));
        out
    }

    /// Position in run order: pretrain 0, stage 1 1, stage 2 2, DAgger round
    /// `r` `2 + r` (the phases' seeds derive from it).
    pub fn index(self) -> usize {
        match self {
            Phase::Pretrain => 0,
            Phase::Stage1 => 1,
            Phase::Stage2 => 2,
            Phase::Dagger(r) => 2 + r,
        }
    }

    /// The DAgger round, if this is one.
    pub fn dagger_round(self) -> Option<usize> {
        match self {
            Phase::Dagger(r) => Some(r),
            _ => None,
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Phase::Pretrain => f.write_str("pretrain"),
            Phase::Stage1 => f.write_str("stage1"),
            Phase::Stage2 => f.write_str("stage2"),
            Phase::Dagger(r) => write!(f, "dagger{r}"),
        }
    }
}

/// A name that is no phase.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown phase {0:?}: expected pretrain, stage1, stage2 or dagger<round>")]
pub struct UnknownPhase(pub String);

impl std::str::FromStr for Phase {
    type Err = UnknownPhase;
    fn from_str(s: &str) -> std::result::Result<Self, UnknownPhase> {
        match s {
            "pretrain" => Ok(Phase::Pretrain),
            "stage1" => Ok(Phase::Stage1),
            "stage2" => Ok(Phase::Stage2),
            other => other
                .strip_prefix("dagger")
                .and_then(|r| r.parse::<usize>().ok())
                .filter(|&r| r >= 1 && format!("dagger{r}") == other)
                .map(Phase::Dagger)
                .ok_or_else(|| UnknownPhase(s.to_owned())),
        }
    }
}

impl TryFrom<String> for Phase {
    type Error = UnknownPhase;
    fn try_from(s: String) -> std::result::Result<Self, UnknownPhase> {
        s.parse()
    }
}

impl From<Phase> for String {
    fn from(p: Phase) -> String {
        p.to_string()
    }
}

/// Where a run stands: the phase (stage or DAgger round) and the next step.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Progress {
    /// The phase (written `stage1`, `stage2`, `dagger1`, ...).
    pub phase: Phase,
    /// The next step to run within the phase.
    pub step: usize,
    /// Whether the phase is finished.
    pub done: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_in_run_order() {
        let all = [
            Phase::Pretrain,
            Phase::Stage1,
            Phase::Stage2,
            Phase::Dagger(1),
            Phase::Dagger(2),
            Phase::Dagger(10),
        ];
        for w in all.windows(2) {
            assert!(w[0] < w[1], "{} < {}", w[0], w[1]);
        }
        for p in all {
            assert_eq!(p.to_string().parse::<Phase>(), Ok(p));
            let json = serde_json::to_string(&p).expect("json");
            assert_eq!(json, format!("\"{p}\""));
            assert_eq!(serde_json::from_str::<Phase>(&json).expect("back"), p);
        }
        for bad in [
            "", "stage3", "dagger", "dagger0", "dagger01", "dagger+1", "daggerx",
        ] {
            assert!(bad.parse::<Phase>().is_err(), "{bad}");
        }
        assert_eq!(
            Phase::training(2),
            vec![
                Phase::Stage1,
                Phase::Stage2,
                Phase::Dagger(1),
                Phase::Dagger(2)
            ]
        );
    }
}
