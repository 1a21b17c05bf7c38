//! The contact-force history as the Green's matrix reads it: recent forces at the full
//! sample rate, older ones as sums over blocks of samples (a multi-rate history).
//!
//! The rail Green's functions are sharp for a few milliseconds after a force (the shear front,
//! the rail's bending waves passing the sleepers) and slower afterwards (the track and
//! subgrade ringing at tens to hundreds of hertz). So the kernel's taps beyond `near` lags are
//! summed in blocks of `block` samples, and each block's mean tap multiplies the sum of the
//! forces of its block. That is exact for a force constant within a block, keeps the response
//! to the static load exact, and costs `near + memory / block` multiply-adds per row instead
//! of one per tap. Blocks are aligned with absolute sample indices, so a block is summed once,
//! when it completes; the `r` forces of the block in progress and the `near` lags before them
//! are read one by one (`near + r` taps at full rate, `r` = 0 .. block - 1; the Green's
//! matrix reads them in a window of a fixed length, [`ForceHistory::recent_row`], and masks
//! the taps before them).
//!
//! Measured against every tap at full rate (the defaults: blocks of 4 beyond 10 ms): the
//! contact-force extremes, effective force and lines of the paper's case, a rigid wheelset,
//! 20 and 95 m/s, flats at 30 and 80 m/s, ISO 3095 roughness and a dipped joint move by at most
//! 0.1 % (blocks of 8 beyond 5 ms: up to 0.6 % on the extremes under roughness). The cross
//! Green's matrices between wheelsets use blocks only where the neighbour's shear front
//! arrives within half the full-rate memory (see [`super::green::GreensMatrix`]).

/// How a history is split: `near` lags at full rate (a multiple of `block`), then `blocks`
/// block sums of `block` samples each, covering `lags` past forces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HistoryLayout {
    pub lags: usize,
    pub near: usize,
    pub block: usize,
    pub blocks: usize,
}

impl HistoryLayout {
    /// The layout for `lags` past taps (the memory without the current step), the first
    /// `near_lags` (rounded down to a multiple of `block`) at full rate.
    pub fn new(lags: usize, near_lags: usize, block: usize) -> Self {
        let block = block.max(1);
        let near = near_lags.min(lags) / block * block;
        Self {
            lags,
            near,
            block,
            blocks: (lags - near).div_ceil(block),
        }
    }

    /// Length of the full-rate window (`near + block - 1` forces, oldest first).
    pub fn near_window(&self) -> usize {
        self.near + self.block - 1
    }

    /// Length of a full-rate kernel row as the Green's matrix stores it: the window rounded
    /// up to whole 8-lane vectors ([`ForceHistory::recent_row`]), so that its dot products
    /// have no scalar tail.
    pub fn near_row(&self) -> usize {
        self.near_window().next_multiple_of(8)
    }
}

/// A ring of the last `len` values, each written twice so that the window of all of them,
/// oldest first, is one contiguous slice.
#[derive(Debug, Clone)]
struct Ring {
    values: Vec<f32>,
    head: usize,
}

impl Ring {
    fn new(len: usize) -> Self {
        Self {
            values: vec![0.0; 2 * len],
            head: 0,
        }
    }

    fn len(&self) -> usize {
        self.values.len() / 2
    }

    fn push(&mut self, value: f32) {
        let len = self.len();
        if len == 0 {
            return;
        }
        self.values[self.head] = value;
        self.values[self.head + len] = value;
        self.head = if self.head + 1 == len {
            0
        } else {
            self.head + 1
        };
    }

    /// All values, oldest first.
    fn window(&self) -> &[f32] {
        // SAFETY: head < len and `values` holds 2 len (`new`, `push`); unchecked because
        // every response of every step reads it.
        unsafe { self.values.get_unchecked(self.head..self.head + self.len()) }
    }

    fn clear(&mut self) {
        self.values.fill(0.0);
        self.head = 0;
    }
}

/// One wheel's past contact forces as deviations from its static load (f32, for the SIMD
/// kernel): every force of the memory at full rate (the cross Green's matrices between
/// wheelsets read them all) and the completed block sums.
#[derive(Debug, Clone)]
pub struct ForceHistory {
    layout: HistoryLayout,
    forces: Ring,
    /// The completed blocks within the near part and the `blocks` beyond it.
    sums: Ring,
    /// Sum of the block in progress [N] and its number of forces (`r`).
    partial: f64,
    filled: usize,
}

impl ForceHistory {
    /// An empty history (every past force equal to the static load).
    pub fn new(layout: HistoryLayout) -> Self {
        Self {
            layout,
            forces: Ring::new(layout.lags.max(layout.near_row())),
            sums: Ring::new(layout.blocks + layout.near / layout.block),
            partial: 0.0,
            filled: 0,
        }
    }

    pub fn layout(&self) -> HistoryLayout {
        self.layout
    }

    /// Appends the newest force deviation [N].
    #[inline(always)]
    pub fn push(&mut self, deviation: f64) {
        self.forces.push(deviation as f32);
        self.partial += deviation;
        self.filled += 1;
        if self.filled == self.layout.block {
            self.sums.push(self.partial as f32);
            self.partial = 0.0;
            self.filled = 0;
        }
    }

    /// Forces of the block in progress (`r`, 0 .. block - 1).
    pub fn filled(&self) -> usize {
        self.filled
    }

    /// The full-rate forces: lags `near + r` .. 1, oldest first (`near + r` values).
    pub fn recent(&self) -> &[f32] {
        let window = self.forces.window();
        &window[window.len() - self.layout.near - self.filled..]
    }

    /// The last [`HistoryLayout::near_row`] forces, oldest first, and how many of them lead
    /// the full-rate ones of [`Self::recent`] (`near_row - near - r`; those are in the block
    /// sums or beyond the memory): the full-rate forces in a window of fixed length.
    pub fn recent_row(&self) -> (&[f32], usize) {
        let window = self.forces.window();
        let row = self.layout.near_row();
        (
            // SAFETY: the ring of forces holds at least near_row of them (`new`).
            unsafe { window.get_unchecked(window.len() - row..) },
            row - self.layout.near - self.filled,
        )
    }

    /// Every force of the memory: lags `lags` .. 1, oldest first.
    pub fn all(&self) -> &[f32] {
        let window = self.forces.window();
        &window[window.len() - self.layout.lags..]
    }

    /// The block sums beyond the full-rate part, oldest first (`blocks` values).
    pub fn blocks(&self) -> &[f32] {
        // SAFETY: the ring of sums holds blocks + near / block of them (`new`).
        unsafe { self.sums.window().get_unchecked(..self.layout.blocks) }
    }

    /// Back to the static load.
    pub fn clear(&mut self) {
        self.forces.clear();
        self.sums.clear();
        self.partial = 0.0;
        self.filled = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every lag 1 ..= lags is read exactly once, at full rate or in the block its force
    /// belongs to, whatever the phase within a block.
    #[test]
    fn covers_every_lag_once() {
        for (lags, near, block) in [
            (999, 100, 8),
            (999, 0, 8),
            (20, 30, 4),
            (10, 3, 1),
            (7, 0, 16),
        ] {
            let layout = HistoryLayout::new(lags, near, block);
            let mut h = ForceHistory::new(layout);
            // The force pushed at step k is k, so that a value or a sum names its lags.
            for step in 1..=200u32 {
                h.push(step as f64);
                let r = h.filled();
                assert_eq!(h.recent().len(), layout.near + r);
                let (row, lead) = h.recent_row();
                assert_eq!((row.len(), &row[lead..]), (layout.near_row(), h.recent()));
                // The full-rate forces are the last near + r (or all), in order.
                assert_eq!(h.all().len(), lags);
                for recent in [h.recent(), h.all()] {
                    for (k, &v) in recent.iter().rev().enumerate() {
                        let expect = step as i64 - k as i64;
                        assert_eq!(v as i64, expect.max(0), "lag {} at step {step}", k + 1);
                    }
                }
                // Block j (oldest first) sums the `block` forces just before the part above.
                for (j, &s) in h.blocks().iter().rev().enumerate() {
                    let newest = step as i64 - (layout.near + r) as i64 - (j * layout.block) as i64;
                    let expect: i64 = (0..layout.block as i64).map(|i| (newest - i).max(0)).sum();
                    assert_eq!(s as i64, expect, "block {j} at step {step} ({layout:?})");
                }
            }
            assert!(layout.near + layout.blocks * layout.block >= lags);
            // ... and no block lies wholly beyond the memory.
            assert!(layout.blocks == 0 || layout.near + (layout.blocks - 1) * layout.block < lags);
        }
    }
}
