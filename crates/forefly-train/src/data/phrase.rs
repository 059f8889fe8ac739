//! The grounding head's labels of a target: its class and colour in the
//! vocabulary of the encoder's presence head (every landmark class of the
//! built-in world times its palette's colours), read from the target's
//! category and description as an episode records them ("car", "red car").
//! Training labels only: the flown policy reads the instruction's words.

use forefly_agent::TargetPhrase;
use forefly_model::InstructionTokenizer;
use forefly_sim::{PALETTE, SemanticClass};

use crate::error::{Result, TrainError};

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

/// The token ids of the answers' words, in the presence head's order: the
/// landmark classes' nouns and the palette's colour names, each as it
/// stands inside a sentence (after a space), for the grounding head's word
/// pointers ([`forefly_model::WordPointer`]).
pub(crate) fn answer_words(tokenizer: &InstructionTokenizer) -> Result<(Vec<u32>, Vec<u32>)> {
    let word = |w: &str| -> Result<u32> {
        let word = format!(" {w}");
        match tokenizer.encode(&word)?.as_slice() {
            [id] => Ok(*id),
            ids => Err(TrainError::AnswerWord {
                word,
                tokens: ids.len(),
            }),
        }
    };
    let classes = SemanticClass::LANDMARKS.iter().map(|c| word(c.noun()));
    let colours = PALETTE.iter().map(|c| word(c.name));
    Ok((
        classes.collect::<Result<_>>()?,
        colours.collect::<Result<_>>()?,
    ))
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

    #[test]
    fn every_answer_word_is_one_token_as_it_stands_in_an_instruction() {
        let tokenizer = InstructionTokenizer::builtin().expect("tokenizer");
        let (classes, colours) = answer_words(&tokenizer).expect("one token each");
        assert_eq!(
            (classes.len(), colours.len()),
            (PHRASE_CLASSES, PALETTE.len())
        );
        let text = "and find the large grey statue near the tall red tower.";
        let ids = tokenizer.encode(text).expect("encode");
        let statue = SemanticClass::LANDMARKS
            .iter()
            .position(|c| *c == SemanticClass::Statue)
            .expect("statue");
        assert!(ids.contains(&classes[statue]), "{ids:?}");
        assert!(ids.contains(&colours[7]) && colours[7] != colours[0]);
        let mut all: Vec<u32> = classes.iter().chain(&colours).copied().collect();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), PHRASE_CLASSES + PALETTE.len());
    }
}
