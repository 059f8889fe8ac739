//! The square's eight symmetries of a down view (quarter turns and
//! mirrors): the pixel detector's training views turned by one, each a
//! rendering of the world the camera could have seen (it looks straight
//! down with a square field of view).

/// The pixel a `size`-square view turned by symmetry `t` (0..8: bit 2 a
/// transpose, bit 0 a mirror in `x`, bit 1 in `y`; 0 the identity) shows at
/// `(y, x)`, as an index into the view as rendered.
fn symmetric_source(size: usize, t: usize, y: usize, x: usize) -> usize {
    let m = size - 1;
    let (mut yy, mut xx) = if t & 4 != 0 { (x, y) } else { (y, x) };
    if t & 1 != 0 {
        xx = m - xx;
    }
    if t & 2 != 0 {
        yy = m - yy;
    }
    yy * size + xx
}

/// One down view's RGB (3 bytes a pixel), semantic and depth bytes turned
/// by symmetry `t` ([`symmetric_source`]).
pub(crate) fn symmetric_view(
    size: usize,
    t: usize,
    rgb: &[u8],
    sem: &[u8],
    dep: &[u8],
) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    let n = size * size;
    let (mut r, mut s, mut d) = (
        Vec::with_capacity(3 * n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for y in 0..size {
        for x in 0..size {
            let q = symmetric_source(size, t, y, x);
            r.extend_from_slice(&rgb[3 * q..3 * q + 3]);
            s.push(sem[q]);
            d.push(dep[q]);
        }
    }
    (r, s, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eight_symmetries_are_distinct_turns_of_the_square() {
        let size = 3;
        let views: Vec<Vec<usize>> = (0..8)
            .map(|t| {
                (0..size * size)
                    .map(|p| symmetric_source(size, t, p / size, p % size))
                    .collect()
            })
            .collect();
        assert_eq!(views[0], (0..9).collect::<Vec<_>>());
        // A mirror in x, a transpose.
        assert_eq!(views[1], vec![2, 1, 0, 5, 4, 3, 8, 7, 6]);
        assert_eq!(views[4], vec![0, 3, 6, 1, 4, 7, 2, 5, 8]);
        for (t, v) in views.iter().enumerate() {
            let mut sorted = v.clone();
            sorted.sort_unstable();
            assert_eq!(
                sorted,
                (0..9).collect::<Vec<_>>(),
                "symmetry {t} is a permutation"
            );
            assert!(views[..t].iter().all(|u| u != v), "symmetry {t} is new");
        }
        // The view's bytes move together: pixel 2's RGB, class and depth.
        let rgb: Vec<u8> = (0..27).collect();
        let sem: Vec<u8> = (0..9).collect();
        let (r, s, d) = symmetric_view(size, 1, &rgb, &sem, &sem);
        assert_eq!((&r[..3], s[0], d[0]), (&[6u8, 7, 8][..], 2, 2));
    }
}
