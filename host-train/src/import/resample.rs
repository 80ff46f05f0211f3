//! Putting sensors that arrive at different rates and times onto one clock.
//!
//! The clock starts at the latest first reading of the required streams and
//! ticks at `rate` Hz until the earliest last reading, so every output sample
//! lies inside every stream. Each stream is linearly interpolated at each
//! tick (between the readings just before and just after it); orientation
//! quaternions are interpolated component-wise after aligning their signs
//! and renormalised (nlerp). Ground-truth reference points are interpolated
//! linearly in time too, and only between the first and the last of them:
//! outside that span a sample has no position.

/// Timestamped readings of one sensor, in time order.
#[derive(Debug, Clone, Default)]
pub struct Stream<const N: usize> {
    /// Times in seconds.
    pub t: Vec<f64>,
    /// Values.
    pub v: Vec<[f64; N]>,
}

impl<const N: usize> Stream<N> {
    /// Appends a reading; out-of-order readings are dropped and counted by the caller.
    pub fn push(&mut self, t: f64, v: [f64; N]) -> bool {
        if let Some(&last) = self.t.last() {
            if t < last {
                return false;
            }
            if t == last {
                // A repeated timestamp: keep the later reading.
                *self.v.last_mut().unwrap() = v;
                return true;
            }
        }
        self.t.push(t);
        self.v.push(v);
        true
    }

    /// Number of readings.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when there is no reading.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The largest interval between consecutive readings, seconds.
    pub fn max_gap(&self) -> f64 {
        self.t.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max)
    }

    /// Median interval between readings, seconds (the stream's own rate).
    pub fn median_interval(&self) -> Option<f64> {
        let mut d: Vec<f64> = self.t.windows(2).map(|w| w[1] - w[0]).collect();
        if d.is_empty() {
            return None;
        }
        d.sort_by(f64::total_cmp);
        Some(d[d.len() / 2])
    }
}

/// Interpolates a stream at increasing times with a moving cursor.
pub struct Cursor<'a, const N: usize> {
    s: &'a Stream<N>,
    i: usize,
}

impl<'a, const N: usize> Cursor<'a, N> {
    /// A cursor at the stream's start.
    pub fn new(s: &'a Stream<N>) -> Self {
        Cursor { s, i: 0 }
    }

    /// The readings just before and after `t` and the weight of the later one;
    /// `None` outside the stream's span. Times must not decrease between calls.
    pub fn bracket(&mut self, t: f64) -> Option<(usize, usize, f64)> {
        let ts = &self.s.t;
        if ts.is_empty() || t < ts[0] || t > *ts.last().unwrap() {
            return None;
        }
        while self.i + 1 < ts.len() && ts[self.i + 1] < t {
            self.i += 1;
        }
        if ts.len() == 1 || ts[self.i] == t {
            return Some((self.i, self.i, 0.0));
        }
        let (a, b) = (self.i, (self.i + 1).min(ts.len() - 1));
        let w = if ts[b] > ts[a] {
            (t - ts[a]) / (ts[b] - ts[a])
        } else {
            0.0
        };
        Some((a, b, w))
    }

    /// Linear interpolation at `t`.
    pub fn at(&mut self, t: f64) -> Option<[f64; N]> {
        let (a, b, w) = self.bracket(t)?;
        let (va, vb) = (self.s.v[a], self.s.v[b]);
        Some(core::array::from_fn(|k| va[k] + (vb[k] - va[k]) * w))
    }

    /// The reading nearer in time to `t` (the earlier at a tie); `None`
    /// outside the stream's span.
    pub fn nearest(&mut self, t: f64) -> Option<[f64; N]> {
        let (a, b, w) = self.bracket(t)?;
        Some(self.s.v[if w > 0.5 { b } else { a }])
    }

    /// Normalised linear interpolation of unit quaternions `[w, x, y, z]` at `t`.
    pub fn quat_at(&mut self, t: f64) -> Option<[f64; N]> {
        let (a, b, w) = self.bracket(t)?;
        let (qa, mut qb) = (self.s.v[a], self.s.v[b]);
        let dot: f64 = (0..N).map(|k| qa[k] * qb[k]).sum();
        if dot < 0.0 {
            qb.iter_mut().for_each(|x| *x = -*x);
        }
        let q: [f64; N] = core::array::from_fn(|k| qa[k] + (qb[k] - qa[k]) * w);
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        (n > 0.0).then(|| core::array::from_fn(|k| q[k] / n))
    }
}

/// The ticks of the common clock over the span shared by `streams`:
/// `(t0, count)`, with tick `k` at `t0 + k / rate`.
pub fn common_clock(spans: &[(f64, f64)], rate: f64) -> Option<(f64, usize)> {
    let start = spans.iter().map(|s| s.0).fold(f64::NEG_INFINITY, f64::max);
    let end = spans.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    if end.partial_cmp(&start) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mut count = ((end - start) * rate).floor() as usize + 1;
    // The ticks are computed as t0 + k / rate: make sure the last one, as
    // computed, is not past the end by a rounding error.
    while count > 1 && start + (count - 1) as f64 / rate > end {
        count -= 1;
    }
    Some((start, count))
}

impl Stream<2> {
    /// Replaces every position `v` by `f(v)` (a change of frame), times kept.
    pub fn map_values(&mut self, f: impl Fn([f64; 2]) -> [f64; 2]) {
        for v in &mut self.v {
            *v = f(*v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_readings_and_refuses_outside() {
        let mut s = Stream::<1>::default();
        s.push(0.0, [0.0]);
        s.push(1.0, [10.0]);
        s.push(3.0, [30.0]);
        let mut c = Cursor::new(&s);
        assert_eq!(c.at(-0.1), None);
        assert_eq!(c.at(0.0), Some([0.0]));
        assert_eq!(c.at(0.5), Some([5.0]));
        assert_eq!(c.at(1.0), Some([10.0]));
        assert_eq!(c.at(2.0), Some([20.0]));
        assert_eq!(c.at(3.0), Some([30.0]));
        assert_eq!(c.at(3.1), None);
    }

    #[test]
    fn clock_lies_inside_every_stream() {
        let (t0, n) = common_clock(&[(0.013, 10.0), (0.051, 9.97)], 50.0).unwrap();
        assert_eq!(t0, 0.051);
        assert!(t0 + (n - 1) as f64 / 50.0 <= 9.97);
        assert!(t0 + n as f64 / 50.0 > 9.97);
        assert!(common_clock(&[(0.0, 1.0), (2.0, 3.0)], 50.0).is_none());
    }

    #[test]
    fn out_of_order_readings_are_refused() {
        let mut s = Stream::<1>::default();
        assert!(s.push(1.0, [1.0]));
        assert!(!s.push(0.5, [2.0]));
        assert!(s.push(1.0, [3.0]));
        assert_eq!(s.v, vec![[3.0]]);
    }
}
