//! Fuzzing the episode JSONL parser (issue 14): arbitrary bytes and
//! mutations of a valid line never panic and never allocate past the
//! bound; what parses is a valid episode.

use forefly_metrics::{parse_episode, read_episodes};
use forefly_testkit::fuzz::{ALLOCATION_BOUND, CASES, PeakAlloc, hostile, largest_allocation};
use proptest::prelude::*;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn valid_line() -> Vec<u8> {
    let text = include_str!("../../../datasets/examples/episodes.jsonl");
    text.lines().next().expect("a line").as_bytes().to_vec()
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn episode_lines(bytes in hostile(valid_line())) {
        let text = String::from_utf8_lossy(&bytes);
        let (parsed, peak) = largest_allocation(|| parse_episode(&text, 1));
        prop_assert!(peak <= ALLOCATION_BOUND, "{peak} bytes");
        if let Ok(ep) = parsed {
            prop_assert!(ep.validate().is_ok());
        }
        // The stream reader over the same bytes, two lines of them.
        let mut two = bytes.clone();
        two.push(b'\n');
        two.extend_from_slice(&bytes);
        let (read, peak) = largest_allocation(|| read_episodes(std::io::Cursor::new(two)));
        prop_assert!(peak <= ALLOCATION_BOUND, "{peak} bytes");
        // The same line twice is the same id twice: never two episodes.
        prop_assert!(read.map_or(true, |eps| eps.len() <= 1));
    }
}

#[test]
fn the_allocator_sees_allocations() {
    let (v, peak) = largest_allocation(|| vec![0u8; 3 << 20]);
    assert_eq!(v.len(), 3 << 20);
    assert!(peak >= 3 << 20, "{peak}");
}
