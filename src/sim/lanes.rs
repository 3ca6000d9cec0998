//! Maxima taken in eight independent lanes, so that the reduction vectorises.
//!
//! `f32::max` orders NaN (it returns the other operand), and a fold of it over a slice compiles
//! to one element at a time: a compare, a max and a blend that each wait for the last, about
//! six cycles an element. The PCG's residual maximum, taken every iteration over some 40,000
//! cells at res 200, cost four times the matrix product beside it that way. A maximum is exact
//! and does not depend on the order its elements are taken in, so eight lanes, combined at the
//! end, give the same bits.

/// The larger of `m` and `a`, `m` if `a` is NaN: [`f32::max`]'s result wherever `m` is not NaN,
/// written as a comparison so that lanes of it compile to vector maxima.
#[inline(always)]
pub fn larger(m: f32, a: f32) -> f32 {
    if a > m { a } else { m }
}

/// The largest `f(x)` over `x`, and 0 if that is larger (or `x` empty); NaN values of `f` are
/// passed over, as a fold of [`f32::max`] from 0 passes them.
#[inline(always)]
pub fn max_in_lanes<T>(x: &[T], f: impl Fn(&T) -> f32) -> f32 {
    let mut lanes = [0.0f32; 8];
    let xs = x.chunks_exact(8);
    for (l, a) in xs.remainder().iter().enumerate() {
        lanes[l] = larger(lanes[l], f(a));
    }
    for a in xs {
        for l in 0..8 {
            lanes[l] = larger(lanes[l], f(&a[l]));
        }
    }
    lanes.into_iter().fold(0.0, larger)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_maxima_equal_a_fold_of_f32_max_bit_for_bit() {
        let specials = [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            -0.0,
            0.0,
            f32::MIN_POSITIVE * 0.5,
        ];
        for n in [0usize, 1, 7, 8, 9, 15, 16, 17, 100] {
            for special in specials {
                for at in [0, n / 2, n.saturating_sub(1)] {
                    let mut x: Vec<f32> =
                        (0..n).map(|k| ((k * 37 % 11) as f32 - 5.0) * 0.3).collect();
                    if n > 0 {
                        x[at] = special;
                    }
                    let fold = x.iter().fold(0.0f32, |m, a| m.max(a.abs()));
                    let lanes = max_in_lanes(&x, |a| a.abs());
                    assert_eq!(lanes.to_bits(), fold.to_bits(), "n {n}, {special} at {at}");
                }
            }
        }
    }
}
