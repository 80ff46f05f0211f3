//! Markov Transition Fields, with the semantics of pyts'
//! `MarkovTransitionField(image_size=S, n_bins=Q, strategy='quantile')`.
//!
//! 1. The raw window (not its PAA) is cut into `Q` quantile bins: the edges
//!    are `numpy.percentile(x, linspace(0, 100, Q + 1)[1:-1])` with linear
//!    interpolation, reproduced operation by operation (the virtual index and
//!    the weight in `f64`, numpy's two-sided `lerp`). For `Q > 2`, an edge
//!    within 1e-8 of the next one is dropped, as pyts does, so repeated values
//!    share a bin. A value goes to bin `#{edges < v}` (`searchsorted`, left).
//! 2. `W[a][b]` counts transitions from bin `a` to bin `b` between
//!    consecutive samples; each row is divided by its sum (an empty row stays
//!    zero).
//! 3. The `n x n` field `M_rc = W[bin(x_r)][bin(x_c)]` is averaged over the
//!    blocks of the PAA segmentation ([`crate::transforms::paa::segment`], disjoint), so
//!    the image is `S x S`. The `n x n` field is never formed: a block's mean
//!    is `sum_ab cnt_j[a] W[a][b] cnt_k[b] / (len_j len_k)`, with `cnt_j[a]`
//!    the number of samples of segment `j` in bin `a`.

use crate::transforms::paa::{self, Segmentation};
use crate::{Error, Real, MAX_BINS, MAX_IMAGE_SIZE};

/// The `q - 1` quantile bin edges of `sorted` (ascending), numpy's
/// `percentile(..., method='linear')`, into `edges[..q - 1]`.
/// Sorts `v` ascending in place: a heapsort, no recursion and no
/// allocation, a few hundred bytes of code where the core slice sort
/// takes 2.7 KB of the board's flash. The values are finite (checked
/// before), so the only values that compare equal with other bits are
/// -0 and +0, whose order the quantiles' comparisons do not see.
fn heapsort<F: Real>(v: &mut [F]) {
    fn sift<F: Real>(v: &mut [F], mut root: usize, end: usize) {
        loop {
            let mut child = 2 * root + 1;
            if child >= end {
                return;
            }
            if child + 1 < end && v[child] < v[child + 1] {
                child += 1;
            }
            if v[root] >= v[child] {
                return;
            }
            v.swap(root, child);
            root = child;
        }
    }
    let n = v.len();
    for start in (0..n / 2).rev() {
        sift(v, start, n);
    }
    for end in (1..n).rev() {
        v.swap(0, end);
        sift(v, 0, end);
    }
}

fn quantile_edges<F: Real>(sorted: &[F], q: usize, edges: &mut [F; MAX_BINS]) {
    let n = sorted.len();
    let step = 100.0 / q as f64; // numpy.linspace(0, 100, q + 1): k * step
    for (k, e) in edges.iter_mut().enumerate().take(q - 1) {
        let quantile = ((k + 1) as f64 * step) / 100.0;
        let virtual_index = (n - 1) as f64 * quantile;
        let (prev, next) = if virtual_index >= (n - 1) as f64 {
            (n - 1, n - 1)
        } else {
            let p = libm::floor(virtual_index) as usize;
            (p, p + 1)
        };
        let gamma = virtual_index - libm::floor(virtual_index);
        let (a, b) = (sorted[prev], sorted[next]);
        let diff = b - a;
        *e = if gamma >= 0.5 {
            b - diff * F::from_f64(1.0 - gamma)
        } else {
            a + diff * F::from_f64(gamma)
        };
    }
}

/// The Markov Transition Field of `series` at side `size` with `bins`
/// quantile bins, row-major into `out[..size * size]`.
///
/// `scratch` must hold at least `series.len()` values (the sorted copy that
/// the quantiles need); nothing is allocated.
///
/// # Errors
/// Size errors of [`paa::paa`], [`Error::BadBins`], [`Error::NonFinite`], and
/// [`Error::BufferTooSmall`] for `out` or `scratch`.
// Not inlined: its tables (about 5 KiB) live only while it runs, not in
// every caller's frame.
#[inline(never)]
pub fn markov_transition_field<F: Real>(
    series: &[F],
    size: usize,
    bins: usize,
    scratch: &mut [F],
    out: &mut [F],
) -> Result<(), Error> {
    let n = series.len();
    paa::check_size(n, size)?;
    if !(2..=MAX_BINS).contains(&bins) {
        return Err(Error::BadBins(bins));
    }
    crate::real::check_finite(series)?;
    if scratch.len() < n {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: scratch.len(),
        });
    }
    if out.len() < size * size {
        return Err(Error::BufferTooSmall {
            needed: size * size,
            got: out.len(),
        });
    }

    // 1. Quantile edges, and pyts' removal of (nearly) repeated edges.
    let sorted = &mut scratch[..n];
    sorted.copy_from_slice(series);
    heapsort(sorted);
    let mut raw = [F::ZERO; MAX_BINS];
    quantile_edges(sorted, bins, &mut raw);
    let mut edges = [F::ZERO; MAX_BINS];
    let mut n_edges = 0;
    for k in 0..bins - 1 {
        let last = k + 1 == bins - 1;
        let repeated = !last && (raw[k + 1].to_f64() - raw[k].to_f64()).abs() <= 1e-8;
        if bins == 2 || !repeated {
            edges[n_edges] = raw[k];
            n_edges += 1;
        }
    }
    let bin_of = |v: F| edges[..n_edges].iter().take_while(|&&e| e < v).count();

    // 2. Transition counts, and per-segment bin counts, in one pass.
    let mut bounds = [0usize; MAX_IMAGE_SIZE + 1];
    for (j, b) in bounds.iter_mut().enumerate().take(size + 1) {
        *b = paa::segment(n, size, j.min(size - 1), Segmentation::Disjoint).0;
    }
    bounds[size] = n;
    // Each segment's bin counts become its shares (below) as soon as the
    // segment is done: no table of counts is kept (4 KiB less stack).
    let mut transitions = [[0u32; MAX_BINS]; MAX_BINS];
    let mut shares = [[F::ZERO; MAX_IMAGE_SIZE]; MAX_BINS];
    let mut prev_bin: Option<usize> = None;
    for j in 0..size {
        let mut seg_counts = [0u32; MAX_BINS];
        for &v in &series[bounds[j]..bounds[j + 1]] {
            let bin = bin_of(v);
            seg_counts[bin] += 1;
            if let Some(p) = prev_bin {
                transitions[p][bin] += 1;
            }
            prev_bin = Some(bin);
        }
        // Counts as floats, divided by the segment length: shares[b][k] is
        // the fraction of segment k's samples that fall in bin b (bin-major,
        // so the loop below runs along k with no dependency between pixels).
        let len = F::from_usize(bounds[j + 1] - bounds[j]);
        for b in 0..bins {
            shares[b][j] = F::from_usize(seg_counts[b] as usize) / len;
        }
    }
    let mut w = [[F::ZERO; MAX_BINS]; MAX_BINS];
    for (row, counts) in w.iter_mut().zip(transitions.iter()).take(bins) {
        let total: u32 = counts[..bins].iter().sum();
        let total = F::from_usize(total.max(1) as usize);
        for (x, &c) in row.iter_mut().zip(counts.iter()).take(bins) {
            *x = F::from_usize(c as usize) / total;
        }
    }

    // 3. Block means of the field: pixel (j, k) = sum_ab sj[a] W[a][b] sk[b],
    // summed over b in order for every pixel.
    for j in 0..size {
        let mut r = [F::ZERO; MAX_BINS];
        for (aa, wa) in w.iter().enumerate().take(bins) {
            let c = shares[aa][j];
            if c == F::ZERO {
                continue;
            }
            for (rb, &wab) in r.iter_mut().zip(wa.iter()).take(bins) {
                *rb = *rb + c * wab;
            }
        }
        let row = &mut out[j * size..(j + 1) * size];
        row.fill(F::ZERO);
        for (&rb, sb) in r[..bins].iter().zip(shares.iter()) {
            for (o, &c) in row.iter_mut().zip(sb[..size].iter()) {
                *o = *o + rb * c;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heapsort_sorts_as_the_slice_sort_does() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for n in [0usize, 1, 2, 3, 7, 64, 351] {
            let mut v: std::vec::Vec<f32> = (0..n)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    // Repeats too: a few hundred distinct values.
                    ((state % 300) as f32 - 150.0) * 0.25
                })
                .collect();
            let mut want = v.clone();
            want.sort_by(f32::total_cmp);
            heapsort(&mut v);
            assert_eq!(v, want, "n = {n}");
        }
    }

    #[test]
    fn constant_window_is_all_ones() {
        let x = [5.5f64; 50];
        let mut scratch = [0.0; 50];
        let mut out = [0.0; 100];
        markov_transition_field(&x, 10, 8, &mut scratch, &mut out).unwrap();
        assert!(out.iter().all(|&v| v == 1.0), "{out:?}");
    }

    #[test]
    fn rows_of_the_unaggregated_field_are_transition_probabilities() {
        // size == n: no aggregation, so pixel (r, c) is W[bin r][bin c].
        let x = [0.0f64, 1.0, 0.0, 1.0, 1.0, 0.0];
        let mut scratch = [0.0; 6];
        let mut out = [0.0; 36];
        markov_transition_field(&x, 6, 2, &mut scratch, &mut out).unwrap();
        // bins: 0 -> {0}, 1 -> {1}; transitions 0->1 x2, 1->0 x2, 1->1 x1
        assert_eq!(out[0], 0.0); // W[0][0]
        assert_eq!(out[1], 1.0); // W[0][1]
        assert_eq!(out[6], 2.0 / 3.0); // W[1][0]
        assert_eq!(out[6 + 3], 1.0 / 3.0); // W[1][1]
    }

    #[test]
    fn refuses_bad_bins_and_small_scratch() {
        let x = [1.0f64, 2.0, 3.0, 4.0];
        let mut out = [0.0; 16];
        let mut scratch = [0.0; 4];
        assert_eq!(
            markov_transition_field(&x, 2, 1, &mut scratch, &mut out),
            Err(Error::BadBins(1))
        );
        assert_eq!(
            markov_transition_field(&x, 2, 4, &mut scratch[..3], &mut out),
            Err(Error::BufferTooSmall { needed: 4, got: 3 })
        );
    }
}
