//! The grounding head's labels of a target: its class and colour in the
//! vocabulary of the encoder's presence head (every landmark class of the
//! built-in world times its palette's colours), read from the target's
//! category and description as an episode records them ("car", "red car").
//! Training labels only: the flown policy reads the instruction's words.

use forefly_agent::TargetPhrase;
use forefly_sim::{PALETTE, SemanticClass};

/// Landmark classes of the presence head, in [`SemanticClass::LANDMARKS`]
/// order (semantic ids from [`SemanticClass::Car`] on).
pub(crate) const PHRASE_CLASSES: usize = SemanticClass::LANDMARKS.len();

/// (class, colour) pairs of the presence head: label `class * 8 + colour`.
pub(crate) const PAIR_LABELS: usize = PHRASE_CLASSES * PALETTE.len();

/// The labels of a target of `category` described as `description`, when
/// both are in the world's vocabulary (a TravelUAV object is not: `None`).
pub(crate) fn target_phrase(category: &str, description: &str) -> Option<TargetPhrase> {
    let class = SemanticClass::LANDMARKS
        .iter()
        .position(|c| c.noun() == category)?;
    let colour = description
        .split_whitespace()
        .find_map(|w| PALETTE.iter().position(|p| p.name == w))?;
    Some(TargetPhrase { class, colour })
}

/// The labels of an episode's target ([`target_phrase`] of its spec).
pub(crate) fn spec_phrase(spec: &forefly_sim::EpisodeSpec) -> Option<TargetPhrase> {
    target_phrase(spec.target.category.noun(), &spec.target.description)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_targets_are_labelled_and_foreign_ones_are_not() {
        assert_eq!(PAIR_LABELS, 48);
        assert_eq!(
            target_phrase("car", "red car"),
            Some(TargetPhrase {
                class: 0,
                colour: 0
            })
        );
        let tent = target_phrase("tent", &format!("large {} tent", PALETTE[3].name));
        assert_eq!(
            tent,
            Some(TargetPhrase {
                class: 4,
                colour: 3
            })
        );
        assert_eq!(target_phrase("kiosk", "kiosk"), None);
        assert_eq!(target_phrase("building", "red building"), None);
        assert_eq!(target_phrase("vehicle", "red vehicle"), None);
    }
}
