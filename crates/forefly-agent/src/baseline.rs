//! The reference policies of a results table, by name.

use forefly_sim::{
    EnvConfig, ExpertPolicy, FixedPolicy, PlannerConfig, Policy, RandomPolicy, START_ALTITUDE_M,
};

use crate::bearing::BearingPolicy;
use crate::error::AgentError;
use crate::guidance::GuidanceConfig;

/// The built-in reference policies: the paper's Random Action and Fixed
/// Action rows, the guidance-only [`BearingPolicy`] with and without the
/// depth rule, and the expert as an upper bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Baseline {
    /// [`RandomPolicy`].
    Random,
    /// [`FixedPolicy`] at 5 m per step.
    Fixed,
    /// [`BearingPolicy`]: the navigation aids alone (ideal landing notice).
    Bearing,
    /// [`BearingPolicy::with_avoidance`]: the aids and TravelUAV's depth
    /// rule assistant (ideal landing notice).
    BearingAvoid,
    /// [`ExpertPolicy`].
    Expert,
}

impl Baseline {
    /// Every baseline, in table order.
    pub const ALL: [Baseline; 5] = [
        Baseline::Random,
        Baseline::Fixed,
        Baseline::Bearing,
        Baseline::BearingAvoid,
        Baseline::Expert,
    ];

    /// Whether it stops on the ideal landing notice (TravelUAV's
    /// ground-truth assistant level), as tables must say.
    pub fn uses_ideal_notice(self) -> bool {
        matches!(self, Baseline::Bearing | Baseline::BearingAvoid)
    }

    /// Its name in tables, files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Baseline::Random => "random",
            Baseline::Fixed => "fixed",
            Baseline::Bearing => "bearing",
            Baseline::BearingAvoid => "bearing-avoid",
            Baseline::Expert => "expert",
        }
    }

    /// The policy; `seed` drives the random one, whose steps are at most
    /// `env`'s UAV step.
    pub fn policy(self, seed: u64, env: &EnvConfig) -> Box<dyn Policy> {
        match self {
            Baseline::Random => Box::new(RandomPolicy::new(seed, env.uav.max_step_m)),
            Baseline::Fixed => Box::new(FixedPolicy::new(5.0)),
            Baseline::Bearing | Baseline::BearingAvoid => {
                // The policy cruises and stops where the expert's routes do.
                let planner = PlannerConfig::default();
                let policy = BearingPolicy::new(
                    GuidanceConfig::default(),
                    planner.cruise_altitude_m - START_ALTITUDE_M,
                    planner.final_altitude_m - START_ALTITUDE_M,
                    planner.step_m,
                );
                Box::new(if self == Baseline::BearingAvoid {
                    policy.with_avoidance()
                } else {
                    policy
                })
            }
            Baseline::Expert => Box::new(ExpertPolicy::new()),
        }
    }
}

impl std::str::FromStr for Baseline {
    type Err = AgentError;
    fn from_str(name: &str) -> Result<Self, AgentError> {
        Baseline::ALL
            .into_iter()
            .find(|b| b.as_str() == name)
            .ok_or_else(|| AgentError::UnknownPolicy {
                name: name.to_owned(),
            })
    }
}

impl std::fmt::Display for Baseline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
