//! A fixed-capacity sliding window over samples.

use heapless::HistoryBuf;

/// The last `N` samples, oldest first; no heap.
///
/// `N` is the window length in samples (7 s at 50 Hz is 350); it is checked
/// at compile time to be non-zero.
#[derive(Debug, Clone)]
pub struct SlidingWindow<T: Copy, const N: usize> {
    buf: HistoryBuf<T, N>,
    pushed: u64,
}

impl<T: Copy, const N: usize> Default for SlidingWindow<T, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy, const N: usize> SlidingWindow<T, N> {
    const NON_EMPTY: () = assert!(N > 0, "a window holds at least one sample");

    /// An empty window.
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::NON_EMPTY;
        SlidingWindow {
            buf: HistoryBuf::new(),
            pushed: 0,
        }
    }

    /// Appends a sample, dropping the oldest once the window is full.
    pub fn push(&mut self, sample: T) {
        self.buf.write(sample);
        self.pushed += 1;
    }

    /// True once `N` samples have been pushed.
    pub fn is_full(&self) -> bool {
        self.buf.len() == N
    }

    /// Samples held (at most `N`).
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// True before the first push (and after [`SlidingWindow::clear`]).
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Samples pushed since creation or the last [`SlidingWindow::clear`].
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Forgets every sample (after a sensor gap, say).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.pushed = 0;
    }

    /// The samples, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        self.buf.oldest_ordered()
    }

    /// Copies the samples, oldest first, into `out`; returns how many.
    pub fn copy_to(&self, out: &mut [T]) -> usize {
        let mut k = 0;
        for (o, s) in out.iter_mut().zip(self.iter()) {
            *o = *s;
            k += 1;
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_last_n_in_order() {
        let mut w: SlidingWindow<u32, 4> = SlidingWindow::new();
        for i in 0..3 {
            w.push(i);
        }
        assert!(!w.is_full());
        for i in 3..10 {
            w.push(i);
        }
        assert!(w.is_full());
        let mut out = [0; 4];
        assert_eq!(w.copy_to(&mut out), 4);
        assert_eq!(out, [6, 7, 8, 9]);
        assert_eq!(w.pushed(), 10);
        w.clear();
        assert!(w.is_empty());
    }
}
