//! The named network sizes, by name: what `--preset` and a run's
//! configuration select.

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::forefly::ForeFlyConfig;

/// A named [`ForeFlyConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// [`ForeFlyConfig::tiny`]: tests and the 15-minute CPU run.
    #[default]
    Tiny,
    /// [`ForeFlyConfig::small`]: CPU training in tens of minutes.
    Small,
    /// [`ForeFlyConfig::paper`]: the paper's 7B dimensions (a GPU's work).
    Paper,
}

impl Preset {
    /// Every preset, smallest first.
    pub const ALL: [Preset; 3] = [Preset::Tiny, Preset::Small, Preset::Paper];

    /// Its name (`tiny`, `small`, `paper`).
    pub fn as_str(self) -> &'static str {
        match self {
            Preset::Tiny => "tiny",
            Preset::Small => "small",
            Preset::Paper => "paper",
        }
    }

    /// The network configuration it names.
    pub fn config(self) -> ForeFlyConfig {
        match self {
            Preset::Tiny => ForeFlyConfig::tiny(),
            Preset::Small => ForeFlyConfig::small(),
            Preset::Paper => ForeFlyConfig::paper(),
        }
    }

    /// Whether a CPU backend can train it in reasonable time and memory.
    pub fn fits_a_cpu(self) -> bool {
        self != Preset::Paper
    }
}

impl std::str::FromStr for Preset {
    type Err = ModelError;
    fn from_str(name: &str) -> Result<Self> {
        Preset::ALL
            .into_iter()
            .find(|p| p.as_str() == name)
            .ok_or_else(|| ModelError::UnknownPreset {
                name: name.to_owned(),
            })
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused() {
        for p in Preset::ALL {
            assert_eq!(p.as_str().parse::<Preset>().expect("known"), p);
            assert_eq!(
                serde_json::to_string(&p).expect("json"),
                format!("\"{}\"", p.as_str())
            );
        }
        assert_eq!(Preset::Small.config().llm, ForeFlyConfig::small().llm);
        let e = "huge".parse::<Preset>().expect_err("unknown");
        assert!(e.to_string().contains("tiny, small or paper"), "{e}");
    }
}
