//! Input ablations: what a flight's model is given in place of the true
//! instruction or the true views, to measure whether it reads and sees
//! (issue 17). A model that ignores its instruction flies as well with
//! another episode's; one that ignores its views flies as well blind.

use forefly_sim::EpisodeSpec;

use crate::error::AgentError;

/// Which instruction each episode is flown with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum Instructions {
    /// The episode's own.
    #[default]
    True,
    /// That of another episode of the same split whose target has another
    /// description ([`shuffle_instructions`] with [`SHUFFLE_SEED`]: the same
    /// pairing in every run).
    Shuffled,
}

/// What the model sees of the five cameras.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum Views {
    /// The rendered views.
    #[default]
    Rendered,
    /// Blank frames (black, zero depth) in place of every view, so the
    /// memories built from them are blank too.
    Blank,
}

/// The inputs a flight gives the model.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Inputs {
    /// The instruction.
    pub instructions: Instructions,
    /// The views.
    pub views: Views,
}

impl Inputs {
    /// The true instruction and views.
    pub const TRUE: Inputs = Inputs {
        instructions: Instructions::True,
        views: Views::Rendered,
    };
    /// Another episode's instruction, the true views.
    pub const SHUFFLED: Inputs = Inputs {
        instructions: Instructions::Shuffled,
        views: Views::Rendered,
    };
    /// The true instruction, blank views.
    pub const BLANK: Inputs = Inputs {
        instructions: Instructions::True,
        views: Views::Blank,
    };

    /// The suffix of a policy flown with these inputs in tables and file
    /// names (`forefly-shuffled`, `forefly-blank`, `forefly-shuffled-blank`);
    /// empty for the true inputs.
    pub fn suffix(&self) -> &'static str {
        match (self.instructions, self.views) {
            (Instructions::True, Views::Rendered) => "",
            (Instructions::Shuffled, Views::Rendered) => "-shuffled",
            (Instructions::True, Views::Blank) => "-blank",
            (Instructions::Shuffled, Views::Blank) => "-shuffled-blank",
        }
    }

    /// The episodes to fly for `specs` with these inputs: `specs` itself, or
    /// with shuffled instructions.
    pub fn specs(&self, specs: &[EpisodeSpec]) -> Vec<EpisodeSpec> {
        match self.instructions {
            Instructions::True => specs.to_vec(),
            Instructions::Shuffled => shuffle_instructions(specs, SHUFFLE_SEED),
        }
    }
}

impl std::str::FromStr for Instructions {
    type Err = AgentError;
    fn from_str(name: &str) -> Result<Self, AgentError> {
        match name {
            "true" => Ok(Instructions::True),
            "shuffled" => Ok(Instructions::Shuffled),
            _ => Err(AgentError::UnknownInput {
                what: "instructions",
                name: name.to_owned(),
                expected: "true or shuffled",
            }),
        }
    }
}

impl std::str::FromStr for Views {
    type Err = AgentError;
    fn from_str(name: &str) -> Result<Self, AgentError> {
        match name {
            "rendered" => Ok(Views::Rendered),
            "blank" => Ok(Views::Blank),
            _ => Err(AgentError::UnknownInput {
                what: "views",
                name: name.to_owned(),
                expected: "rendered or blank",
            }),
        }
    }
}

/// The seed of the instruction pairing of every run's shuffled rows.
pub const SHUFFLE_SEED: u64 = 17;

/// `specs` with each episode's instruction replaced by that of another
/// episode of the same split whose target's description differs: episode
/// `i` of a split's `n` takes that of episode `(i + k) mod n`, `k` drawn
/// from `seed` and the split in `1..n`, moving on to the next index while the target's
/// description is the same. Deterministic; targets, starts and routes are
/// kept. An episode whose split has no other target description keeps its
/// own instruction (a split of one episode, say).
pub fn shuffle_instructions(specs: &[EpisodeSpec], seed: u64) -> Vec<EpisodeSpec> {
    let mut out = specs.to_vec();
    for (s, split) in forefly_metrics::Split::ALL.into_iter().enumerate() {
        // A split's own draw: its pairing does not depend on the other
        // splits of the list.
        let mut rng = forefly_sim::Rng::derive(seed, 0x5807 ^ ((s as u64) << 16));
        let members: Vec<usize> = (0..specs.len())
            .filter(|&i| specs[i].split == split)
            .collect();
        let n = members.len();
        if n < 2 {
            continue;
        }
        let k = 1 + rng.below(n - 1);
        for (pos, &i) in members.iter().enumerate() {
            let other = (0..n)
                .map(|step| members[(pos + k + step) % n])
                .find(|&j| specs[j].target.description != specs[i].target.description);
            if let Some(j) = other {
                out[i].instruction = specs[j].instruction.clone();
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use forefly_metrics::Split;
    use forefly_sim::{Purpose, WorldCache};

    #[test]
    fn shuffled_instructions_name_another_target_and_keep_the_rest() {
        let mut worlds = WorldCache::default();
        let mut specs = worlds
            .episodes(Split::Seen, Purpose::Eval, 6)
            .expect("episodes");
        specs.extend(
            worlds
                .episodes(Split::UnseenObject, Purpose::Eval, 4)
                .expect("episodes"),
        );
        let a = shuffle_instructions(&specs, SHUFFLE_SEED);
        assert_eq!(
            a,
            shuffle_instructions(&specs, SHUFFLE_SEED),
            "the same pairing every run"
        );
        for (old, new) in specs.iter().zip(&a) {
            assert_ne!(old.instruction, new.instruction, "{}", old.id);
            let donor = specs
                .iter()
                .find(|s| s.instruction == new.instruction)
                .expect("taken from an episode");
            assert_eq!(donor.split, old.split, "{}", old.id);
            assert_ne!(donor.target.description, old.target.description);
            assert_eq!(
                (&new.id, &new.target, &new.start, &new.gt_path),
                (&old.id, &old.target, &old.start, &old.gt_path)
            );
        }
        assert_eq!(Inputs::TRUE.specs(&specs), specs);
        assert_eq!(Inputs::SHUFFLED.suffix(), "-shuffled");
        assert_eq!(Inputs::BLANK.suffix(), "-blank");
        assert!("sideways".parse::<Views>().is_err());
        assert_eq!(
            "shuffled".parse::<Instructions>().ok(),
            Some(Instructions::Shuffled)
        );
    }
}
