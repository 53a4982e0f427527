//! Order statistics of measured values (solve times, errors): the median
//! and nearest-rank percentiles, with one definition for the whole
//! workspace.
//!
//! Both functions take values **sorted ascending** and return `None` for an
//! empty slice, so that every caller decides what an empty run shows (zero,
//! NaN, "n/a") instead of each picking its own default.
//!
//! ```
//! use nmpc_core::stats::{median, nearest_rank};
//!
//! let sorted = [10.0, 20.0, 30.0, 40.0];
//! assert_eq!(median(&sorted), Some(25.0));
//! assert_eq!(nearest_rank(&sorted, 95), Some(40.0));
//! assert_eq!(median::<f64>(&[]), None);
//! ```

use std::time::Duration;

/// Values with a midpoint: what the median of an even count needs.
pub trait Midpoint: Copy {
    /// The value halfway between `a` and `b`.
    fn midpoint(a: Self, b: Self) -> Self;
}

impl Midpoint for f64 {
    fn midpoint(a: Self, b: Self) -> Self {
        0.5 * (a + b)
    }
}

impl Midpoint for Duration {
    fn midpoint(a: Self, b: Self) -> Self {
        // Halving each term first cannot overflow; the lost half nanosecond
        // of two odd counts is put back.
        let odd_both = (a.subsec_nanos() % 2 == 1) && (b.subsec_nanos() % 2 == 1);
        a / 2 + b / 2 + Duration::from_nanos(u64::from(odd_both))
    }
}

/// The median of values sorted ascending: the middle value for an odd
/// count, the midpoint of the two middle values for an even count; `None`
/// when `sorted` is empty.
pub fn median<T: Midpoint>(sorted: &[T]) -> Option<T> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(T::midpoint(sorted[n / 2 - 1], sorted[n / 2])),
    }
}

/// The `percent`-th percentile of values sorted ascending by the
/// nearest-rank method: the `ceil(percent / 100 * n)`-th smallest value
/// (1-based; computed in integers, so no rounding error moves the rank).
///
/// `None` when `sorted` is empty or `percent` is outside `1..=100`.
pub fn nearest_rank<T: Copy>(sorted: &[T], percent: u32) -> Option<T> {
    let n = sorted.len();
    if n == 0 || !(1..=100).contains(&percent) {
        return None;
    }
    let rank = (percent as usize * n).div_ceil(100);
    Some(sorted[rank.clamp(1, n) - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[1.0, 2.0, 7.0]), Some(2.0));
        // (2 + 7) / 2 by hand.
        assert_eq!(median(&[1.0, 2.0, 7.0, 9.0]), Some(4.5));
        assert_eq!(median(&[5.0]), Some(5.0));
        assert_eq!(median::<f64>(&[]), None);
    }

    #[test]
    fn median_of_durations_keeps_the_nanoseconds() {
        let d = |ns| Duration::from_nanos(ns);
        // (3 + 5) / 2 = 4 ns: both halves lose 0.5 ns.
        assert_eq!(median(&[d(3), d(5)]), Some(d(4)));
        // (2 + 5) / 2 = 3.5 ns, truncated to 3.
        assert_eq!(median(&[d(2), d(5)]), Some(d(3)));
        let big = Duration::MAX;
        assert_eq!(median(&[big, big]), Some(big));
    }

    #[test]
    fn nearest_rank_by_hand() {
        let twenty: Vec<f64> = (1..=20).map(f64::from).collect();
        // ceil(0.95 * 20) = 19.
        assert_eq!(nearest_rank(&twenty, 95), Some(19.0));
        let twentyone: Vec<f64> = (1..=21).map(f64::from).collect();
        // ceil(0.95 * 21) = ceil(19.95) = 20.
        assert_eq!(nearest_rank(&twentyone, 95), Some(20.0));
        // ceil(0.5 * 4) = 2: the lower middle value, not the midpoint.
        assert_eq!(nearest_rank(&[10.0, 20.0, 30.0, 40.0], 50), Some(20.0));
        // ceil(0.01 * 3) = 1; ceil(1.0 * 3) = 3.
        assert_eq!(nearest_rank(&[1.0, 2.0, 3.0], 1), Some(1.0));
        assert_eq!(nearest_rank(&[1.0, 2.0, 3.0], 100), Some(3.0));
        assert_eq!(nearest_rank(&[5.0], 95), Some(5.0));
    }

    #[test]
    fn nearest_rank_refuses_empty_input_and_bad_percentages() {
        assert_eq!(nearest_rank::<f64>(&[], 95), None);
        assert_eq!(nearest_rank(&[1.0], 0), None);
        assert_eq!(nearest_rank(&[1.0], 101), None);
    }
}
