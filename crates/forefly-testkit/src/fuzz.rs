//! Fuzzing the parsers (issue 14): proptest strategies of hostile inputs,
//! arbitrary bytes and mutations of a valid file, and [`PeakAlloc`], a
//! global allocator that records the largest single allocation of the
//! current thread, so a test can assert that no input drives an allocation
//! past the bounds (docs/limits.md) instead of only hoping it does not.
//!
//! A fuzz test binary installs it with
//! `#[global_allocator] static A: PeakAlloc = PeakAlloc;` and wraps each
//! parse in [`largest_allocation`].

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use proptest::prelude::*;

/// Cases per parser and strategy.
pub const CASES: u32 = 1000;

/// No allocation of a fuzzed parse may exceed this, bytes (the inputs are
/// a few KiB; a declared size taken on trust is what would exceed it).
pub const ALLOCATION_BOUND: usize = 64 << 20;

thread_local! {
    // Const-initialised and without a destructor: touching it never
    // allocates, as an allocator requires.
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn record(size: usize) {
    let _ = LARGEST.try_with(|c| c.set(c.get().max(size)));
}

/// The system allocator, recording the largest request per thread.
#[derive(Debug, Clone, Copy, Default)]
pub struct PeakAlloc;

#[allow(unsafe_code)]
// SAFETY: every method forwards to `System` with the caller's arguments
// unchanged; the recording touches a const thread-local `Cell` only.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        // SAFETY: the caller's contract is `System.alloc`'s.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        // SAFETY: as `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` through this allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        record(new_size);
        // SAFETY: as `dealloc`; the caller's contract is `System.realloc`'s.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns its result with the largest single allocation it
/// made on this thread, bytes (0 unless [`PeakAlloc`] is the allocator).
pub fn largest_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|c| c.set(0));
    let out = f();
    (out, LARGEST.with(Cell::get))
}

/// Arbitrary bytes, up to 2 KiB.
pub fn arbitrary_bytes() -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(any::<u8>(), 0..2048)
}

/// Tokens a hostile edit splices in: huge, negative, non-finite and
/// mistyped values, and structure.
const TOKENS: [&str; 16] = [
    "1e999",
    "-1",
    "18446744073709551615",
    "99999999999999999999999",
    "1000000000",
    "NaN",
    "null",
    "\"yes\"",
    "[]",
    "{}",
    "[[[[[[[[",
    ",",
    ":",
    "\"",
    "\\u0000",
    "-0.0e-400",
];

/// One edit of a file.
#[derive(Debug, Clone)]
enum Edit {
    /// Overwrite the byte at (position mod len).
    Flip(usize, u8),
    /// Insert a token at (position mod len + 1).
    Splice(usize, usize),
    /// Remove (position mod len) .. + n.
    Delete(usize, usize),
    /// Cut the file at (position mod len + 1).
    Truncate(usize),
    /// Replace the number that starts at or after (position mod len) by a token.
    Number(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Flip(p, b)),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(p, t)| Edit::Splice(p, t)),
        (any::<usize>(), 1..32usize).prop_map(|(p, n)| Edit::Delete(p, n)),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(p, t)| Edit::Number(p, t)),
    ]
}

fn apply(bytes: &mut Vec<u8>, e: &Edit) {
    let len = bytes.len().max(1);
    match *e {
        Edit::Flip(p, b) => {
            if let Some(x) = bytes.get_mut(p % len) {
                *x = b;
            }
        }
        Edit::Splice(p, t) => {
            let at = (p % len + 1).min(bytes.len());
            bytes.splice(at..at, TOKENS[t].bytes());
        }
        Edit::Delete(p, n) => {
            let from = (p % len).min(bytes.len());
            let to = (from + n).min(bytes.len());
            bytes.drain(from..to);
        }
        Edit::Truncate(p) => bytes.truncate(p % len + 1),
        Edit::Number(p, t) => {
            let from = p % len;
            let Some(start) = bytes
                .iter()
                .skip(from)
                .position(u8::is_ascii_digit)
                .map(|i| i + from)
            else {
                return;
            };
            let end = bytes[start..]
                .iter()
                .position(|b| {
                    !(b.is_ascii_digit() || matches!(b, b'.' | b'e' | b'E' | b'-' | b'+'))
                })
                .map_or(bytes.len(), |i| i + start);
            bytes.splice(start..end, TOKENS[t].bytes());
        }
    }
}

/// `valid` after one to eight random edits (byte flips, hostile tokens
/// spliced in or replacing a number, deletions, truncation).
pub fn mutations(valid: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(edit(), 1..8).prop_map(move |edits| {
        let mut bytes = valid.clone();
        for e in &edits {
            apply(&mut bytes, e);
        }
        bytes
    })
}

/// Arbitrary bytes or a mutation of `valid`, half and half.
pub fn hostile(valid: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![arbitrary_bytes(), mutations(valid)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edits_do_what_they_say() {
        let mut b = b"{\"a\": 12.5}".to_vec();
        apply(&mut b, &Edit::Number(0, 0));
        assert_eq!(b, b"{\"a\": 1e999}");
        apply(&mut b, &Edit::Truncate(3));
        assert_eq!(b, b"{\"a\"");
        apply(&mut b, &Edit::Delete(1, 100));
        assert_eq!(b, b"{");
        apply(&mut b, &Edit::Splice(0, 6));
        assert_eq!(b, b"{null");
        let mut empty = Vec::new();
        apply(&mut empty, &Edit::Flip(5, 1));
        apply(&mut empty, &Edit::Truncate(5));
        assert!(empty.is_empty());
    }
}
