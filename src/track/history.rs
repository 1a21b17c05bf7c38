//! The contact-force history as the Green's matrix reads it: recent forces at the full
//! sample rate, older ones through sums weighted by hat functions (a multi-rate history).
//!
//! The rail Green's functions are sharp for a few milliseconds after a force (the shear front,
//! the rail's bending waves passing the sleepers) and slower afterwards (the track and
//! subgrade ringing at tens to hundreds of hertz). So beyond `near` lags the kernel acts
//! through nodes every `block` lags (at lags `near + b block`, b >= 0): the response to the
//! older forces is `sum_b c_b S_b`, `S_b = sum_j hat_b(j) Q_(n - j)` the forces' sum under
//! node b's hat (half-width `block`), with the weights `c_b` that make it exact for every
//! force linear between the nodes (the Green's matrix solves for them per row,
//! `NodeSolve` in [`super::green`]): `near + memory / block` multiply-adds per row instead
//! of one per tap, and an error of second order in the node spacing where the force is
//! smooth (block sums, the forerunner, were exact only for a force constant within a block,
//! the kernel's tail at 4 lags is not smooth). Node 0's hat reaches the first `block - 1`
//! lags beyond `near`; those are read at full rate with the hat's weights (a full-rate
//! window of `near + block - 1` lags). Node b >= 1's sum is a triangle-weighted sum of
//! `2 block - 1` forces about its lag, the same filter for every node and step, so it is
//! made once per step (the sum of the last `block` sums of `block` forces: running sums)
//! and kept in one of `block` windows by the step's index modulo `block`; the sums a step
//! reads (every `block`-th, back from `near + block` lags) all lie in the window of the
//! newest.
//!
//! Measured against every tap at full rate (the defaults: nodes every 4 lags beyond 10 ms):
//! the contact-force extremes, effective force and lines of the paper's case, a rigid
//! wheelset, 20 and 95 m/s, flats at 30 and 80 m/s, ISO 3095 roughness and a dipped joint
//! move by at most 0.1 %. The cross Green's matrices between wheelsets use the nodes only
//! where the neighbour's shear front arrives within half the full-rate memory (see
//! [`super::green::GreensMatrix`]).

/// How a history is split: `near` lags at full rate (a multiple of `block`, at least one
/// `block` where there are nodes), then the sums of `nodes` nodes `block` lags apart,
/// covering `lags` past forces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HistoryLayout {
    pub lags: usize,
    pub near: usize,
    /// Lags between two nodes (`numerics.tail_block`; the name from the block sums before).
    pub block: usize,
    pub nodes: usize,
}

impl HistoryLayout {
    /// The layout for `lags` past taps (the memory without the current step), the first
    /// `near_lags` (rounded down to a multiple of `block`, and at least one block: node 0 is
    /// a tap) at full rate.
    pub fn new(lags: usize, near_lags: usize, block: usize) -> Self {
        let block = block.max(1);
        let whole_blocks = near_lags.min(lags) / block * block;
        let near = if block > 1 {
            whole_blocks.max(block.min(lags))
        } else {
            whole_blocks
        };
        Self {
            lags,
            near,
            block,
            nodes: (lags - near).div_ceil(block),
        }
    }

    /// Length of the full-rate window: the `near` lags and the `block - 1` beyond them that
    /// node 0's hat reaches (none without nodes).
    pub fn near_window(&self) -> usize {
        if self.nodes == 0 {
            self.near
        } else {
            self.near + self.block - 1
        }
    }

    /// Length of a full-rate kernel row as the Green's matrix stores it: the window rounded
    /// up to whole 8-lane vectors (the row's first taps zero), so that its dot products have
    /// no scalar tail ([`ForceHistory::recent`]).
    pub fn near_row(&self) -> usize {
        self.near_window().next_multiple_of(8)
    }
}

/// The last `len` values, oldest first, in one contiguous window that slides along a
/// buffer of `len + slack`: a push writes one value after the window, and when the buffer is
/// full the window is copied back to its start (once every `slack` pushes).
#[derive(Debug, Clone)]
struct Sliding {
    values: Vec<f32>,
    len: usize,
    /// One past the newest value (the window is `end - len .. end`).
    end: usize,
}

impl Sliding {
    fn new(len: usize) -> Self {
        // A slack of at least the window: the copy costs at most one value per push.
        let slack = len.max(256);
        Self {
            values: vec![0.0; len + slack],
            len,
            end: len,
        }
    }

    #[inline(always)]
    fn push(&mut self, value: f32) {
        if self.end == self.values.len() {
            self.values.copy_within(self.end - self.len.., 0);
            self.end = self.len;
        }
        // SAFETY: end < values.len() (just made so).
        unsafe { *self.values.get_unchecked_mut(self.end) = value };
        self.end += 1;
    }

    /// Overwrites the value of the last push (there must have been one).
    #[inline(always)]
    fn set_newest(&mut self, value: f32) {
        self.values[self.end.wrapping_sub(1)] = value;
    }

    /// All values, oldest first.
    #[inline(always)]
    fn window(&self) -> &[f32] {
        // SAFETY: len <= end <= values.len() (`new`, `push`); unchecked because every
        // response of every step reads it.
        unsafe { self.values.get_unchecked(self.end - self.len..self.end) }
    }

    fn clear(&mut self) {
        self.values.fill(0.0);
        self.end = self.len;
    }
}

/// One wheel's past contact forces as deviations from its static load (f32, for the SIMD
/// kernel): every force of the memory at full rate (the cross Green's matrices between
/// wheelsets read them all) and the nodes' hat-weighted sums; the newest also in f64, from
/// which the Green's matrices apply lag 1 (their rows' lag-1 taps are zero, see
/// [`super::green::GreensMatrix`]).
#[derive(Debug, Clone)]
pub struct ForceHistory {
    layout: HistoryLayout,
    /// `layout.near_row()`, read at every step.
    near_row: usize,
    forces: Sliding,
    /// The newest deviation [N].
    newest: f64,
    /// Whether lag 1 lies in the full-rate window (every layout but the one without it,
    /// `near = 0` with `block = 1`, whose node sums start at lag 1), so that
    /// [`Self::push_deferred`] can leave what only lag 1 is written to for later.
    defers: bool,
    /// The last `block` deviations in f64 by residue, and their running sum; the last
    /// `block` such sums, and their running sum (`block` times the triangle-weighted sum of
    /// the last `2 block - 1` deviations about the one `block - 1` steps back). Running sums
    /// in f64 drift by rounding as a random walk: after 1e8 steps (1.4 hours at 20 kHz),
    /// roundings of ~1e-11 N each add up to ~1e-7 N, far below the f32 rounding of the sums
    /// kept (~0.01 N).
    latest: Vec<f64>,
    box_sum: f64,
    boxes: Vec<f64>,
    triangle: f64,
    /// Per step index modulo `block`: the triangle-weighted sums made at those steps (`block`
    /// times a node's hat sum), the `nodes` a step reads and the `near / block` newer ones.
    sums: Vec<Sliding>,
    /// Where the next force goes in `latest` and `boxes`, and so the window of its sum.
    residue: usize,
}

impl ForceHistory {
    /// An empty history (every past force equal to the static load).
    pub fn new(layout: HistoryLayout) -> Self {
        let sums = layout.nodes + layout.near / layout.block;
        Self {
            layout,
            near_row: layout.near_row(),
            forces: Sliding::new(layout.lags.max(layout.near_row())),
            newest: 0.0,
            defers: layout.near_window() >= 1,
            latest: vec![0.0; layout.block],
            box_sum: 0.0,
            boxes: vec![0.0; layout.block],
            triangle: 0.0,
            sums: vec![Sliding::new(sums); layout.block],
            residue: 0,
        }
    }

    pub fn layout(&self) -> HistoryLayout {
        self.layout
    }

    /// Appends the newest force deviation [N].
    #[inline(always)]
    pub fn push(&mut self, deviation: f64) {
        self.newest = deviation;
        self.forces.push(deviation as f32);
        let k = self.residue;
        let sum = self.node_sum_with(k, deviation);
        // SAFETY: residue < block, the length of `sums` (`new`).
        unsafe { self.sums.get_unchecked_mut(k).push(sum) };
        self.residue = if k + 1 == self.layout.block { 0 } else { k + 1 };
    }

    /// [`Self::push`] in two halves: this one leaves the newest force and the newest node
    /// sum in the f32 windows at zero, [`Self::complete_push`] writes them. In between, every
    /// Green's matrix reads the history as after the whole push (lag 1 from the f64 newest,
    /// the node sums from `near + block` lags on), while its reads do not wait on the
    /// stores of the force just solved: the solver's one-wheelset loop reads the next
    /// step's response there (`GreensMatrixSolver`), 6 % faster. Where lag 1 is read through
    /// a node sum (`near = 0`, `block = 1`), the whole push is done here.
    #[inline(always)]
    pub(crate) fn push_deferred(&mut self, deviation: f64) {
        if !self.defers {
            return self.push(deviation);
        }
        self.newest = deviation;
        self.forces.push(0.0);
        let k = self.residue;
        // SAFETY: residue < block, the length of `sums` (`new`).
        unsafe { self.sums.get_unchecked_mut(k).push(0.0) };
        self.residue = if k + 1 == self.layout.block { 0 } else { k + 1 };
    }

    /// Completes [`Self::push_deferred`] (the same state as [`Self::push`]); once after it.
    #[inline(always)]
    pub(crate) fn complete_push(&mut self) {
        if !self.defers {
            return;
        }
        let deviation = self.newest;
        self.forces.set_newest(deviation as f32);
        let k = if self.residue == 0 {
            self.layout.block - 1
        } else {
            self.residue - 1
        };
        let sum = self.node_sum_with(k, deviation);
        // SAFETY: k < block, the length of `sums` (`new`).
        unsafe { self.sums.get_unchecked_mut(k).set_newest(sum) };
    }

    /// The newest deviation, as pushed [N] (0 before the first).
    #[inline(always)]
    pub fn newest(&self) -> f64 {
        self.newest
    }

    /// The running sums moved on by `deviation` at residue `k`: the node sum it makes.
    #[inline(always)]
    fn node_sum_with(&mut self, k: usize, deviation: f64) -> f32 {
        // SAFETY: k < block, the length of `latest` and `boxes` (`new`).
        unsafe {
            // The newest value in, the one `block` steps older out.
            let oldest = self.latest.get_unchecked_mut(k);
            self.box_sum += deviation - *oldest;
            *oldest = deviation;
            let oldest = self.boxes.get_unchecked_mut(k);
            self.triangle += self.box_sum - *oldest;
            *oldest = self.box_sum;
        }
        self.triangle as f32
    }

    /// The last [`HistoryLayout::near_row`] forces, oldest first: lags `near_row` .. 1 (the
    /// full-rate window's, and before them `near_row - near_window` that the kernel's zero
    /// taps drop).
    #[inline(always)]
    pub fn recent(&self) -> &[f32] {
        let window = self.forces.window();
        // SAFETY: the window of forces holds at least near_row of them (`new`).
        unsafe { window.get_unchecked(window.len() - self.near_row..) }
    }

    /// Every force of the memory: lags `lags` .. 1, oldest first.
    pub fn all(&self) -> &[f32] {
        let window = self.forces.window();
        &window[window.len() - self.layout.lags..]
    }

    /// The hat-weighted sums of nodes `nodes` .. 1, oldest first, each times `block`: node
    /// b's is `sum_i (block - |i|) Q` at lag `near + b block + i`, |i| < block.
    #[inline(always)]
    pub fn node_sums(&self) -> &[f32] {
        let newest = if self.residue == 0 {
            self.layout.block - 1
        } else {
            self.residue - 1
        };
        // SAFETY: newest < block windows, each of nodes + near / block sums (`new`).
        unsafe {
            self.sums
                .get_unchecked(newest)
                .window()
                .get_unchecked(..self.layout.nodes)
        }
    }

    /// Back to the static load.
    pub fn clear(&mut self) {
        self.forces.clear();
        self.newest = 0.0;
        self.latest.fill(0.0);
        self.boxes.fill(0.0);
        (self.box_sum, self.triangle) = (0.0, 0.0);
        self.sums.iter_mut().for_each(Sliding::clear);
        self.residue = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (lags, near, block) of the tests' layouts: the default's, none at full rate, all at
    /// full rate, every tap a node, a memory shorter than a block, lag 1 in a node sum.
    const LAYOUTS: [(usize, usize, usize); 7] = [
        (999, 100, 8),
        (999, 0, 8),
        (20, 30, 4),
        (10, 3, 1),
        (7, 0, 16),
        (999, 200, 4),
        (40, 0, 1),
    ];

    /// The full-rate window holds the last forces in order, and node b's sum weights the
    /// forces about lag `near + b block` by their hat, at every step; the nodes cover the
    /// memory.
    #[test]
    fn nodes_weight_the_forces_by_their_hats() {
        for (lags, near, block) in LAYOUTS {
            let layout = HistoryLayout::new(lags, near, block);
            let mut h = ForceHistory::new(layout);
            // The force pushed at step k is k, so that a value or a sum names its lags: lag
            // j holds step - j + 1 (0 before the first step).
            for step in 1..=2500i64 {
                h.push(step as f64);
                let force = |lag: i64| (step - lag + 1).max(0);
                let recent = h.recent();
                assert_eq!(recent.len(), layout.near_row());
                assert_eq!(h.all().len(), lags);
                let lead = layout.near_row() - layout.near_window();
                for window in [&recent[lead..], h.all()] {
                    for (k, &v) in window.iter().rev().enumerate() {
                        assert_eq!(
                            v as i64,
                            force(k as i64 + 1),
                            "lag {} at step {step}",
                            k + 1
                        );
                    }
                }
                let b = layout.block as i64;
                for (node, &s) in h.node_sums().iter().rev().enumerate() {
                    let at = (layout.near + (node + 1) * layout.block) as i64;
                    let expect: i64 = (1 - b..b).map(|i| (b - i.abs()) * force(at + i)).sum();
                    assert_eq!(
                        s as i64,
                        expect,
                        "node {} at step {step} ({layout:?})",
                        node + 1
                    );
                }
            }
            assert!(layout.near + layout.nodes * layout.block >= lags);
            // ... and no node's hat lies wholly beyond the memory.
            assert!(layout.nodes == 0 || layout.near + (layout.nodes - 1) * layout.block < lags);
            assert!(layout.block == 1 || layout.near >= layout.block.min(lags));
        }
    }

    /// Between its halves a deferred push reads as the whole push wherever a Green's matrix
    /// reads (lag 1 from `newest`, the node sums), the full-rate windows with lag 1 at zero
    /// (a matrix's lag-1 tap is zero there); completed, it is the whole push. Where lag 1 is
    /// a node sum's (`near = 0`, `block = 1`), it is the whole push at once.
    #[test]
    fn a_deferred_push_reads_as_the_whole_push() {
        for (lags, near, block) in LAYOUTS {
            let layout = HistoryLayout::new(lags, near, block);
            let defers = layout.near_window() >= 1;
            let (mut whole, mut deferred) = (ForceHistory::new(layout), ForceHistory::new(layout));
            for step in 1..=700 {
                let deviation = 1e3 * (0.37 * step as f64).sin();
                whole.push(deviation);
                deferred.push_deferred(deviation);
                assert_eq!(deferred.newest(), deviation);
                assert_eq!(
                    deferred.node_sums(),
                    whole.node_sums(),
                    "{layout:?}, step {step}"
                );
                for (d, w) in [
                    (deferred.all(), whole.all()),
                    (deferred.recent(), whole.recent()),
                ] {
                    let Some((&lag_one, older)) = d.split_last() else {
                        continue;
                    };
                    let (&whole_lag_one, whole_older) = w.split_last().unwrap();
                    assert_eq!(older, whole_older, "{layout:?}, step {step}");
                    assert_eq!(lag_one, if defers { 0.0 } else { whole_lag_one });
                }
                deferred.complete_push();
                assert_eq!(deferred.all(), whole.all());
                assert_eq!(deferred.recent(), whole.recent());
                assert_eq!(deferred.node_sums(), whole.node_sums());
            }
            assert_eq!(deferred.triangle.to_bits(), whole.triangle.to_bits());
        }
    }
}
