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
    /// a tap, and lag 1 is at full rate) at full rate.
    pub fn new(lags: usize, near_lags: usize, block: usize) -> Self {
        let block = block.max(1);
        let whole_blocks = near_lags.min(lags) / block * block;
        let near = whole_blocks.max(block.min(lags));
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

    /// The `n` values before the newest `skipped`, oldest first (`n + skipped <= len`).
    #[inline(always)]
    fn before_newest(&self, skipped: usize, n: usize) -> &[f32] {
        debug_assert!(n + skipped <= self.len);
        let end = self.end - skipped;
        // SAFETY: n + skipped <= len <= end <= values.len() (the caller's, `new`, `push`);
        // unchecked because every response of every step reads it.
        unsafe { self.values.get_unchecked(end - n..end) }
    }

    fn clear(&mut self) {
        self.values.fill(0.0);
        self.end = self.len;
    }
}

/// One wheel's past contact forces as deviations from its static load (f32, for the SIMD
/// kernel): every force of the memory at full rate (the cross Green's matrices between
/// wheelsets read them all) and the nodes' hat-weighted sums; the newest also in f64, from
/// which the Green's matrices apply lag 1 (their rows hold lags 2 on, see
/// [`super::green::GreensMatrix`]): so the dot products of the next step's response read
/// nothing the force just solved is still being stored to.
#[derive(Debug, Clone)]
pub struct ForceHistory {
    layout: HistoryLayout,
    /// The newest node sums of a window that a step does not read (`near / block`).
    skipped_sums: usize,
    forces: Sliding,
    /// The newest deviation [N].
    newest: f64,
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
        let skipped_sums = layout.near / layout.block;
        let sums = layout.nodes + skipped_sums;
        Self {
            layout,
            skipped_sums,
            // Lag 1 and the lags before it the rows read.
            forces: Sliding::new(1 + layout.lags.max(layout.near_row())),
            newest: 0.0,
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

    /// What a Green's matrix reads of this history now.
    #[inline(always)]
    pub fn read(&self) -> HistoryRead<'_> {
        let newest_sums = if self.residue == 0 {
            self.layout.block - 1
        } else {
            self.residue - 1
        };
        HistoryRead {
            older: self.forces.before_newest(1, self.forces.len - 1),
            // SAFETY: newest_sums < block, the length of `sums` (`new`).
            node_sums: unsafe { self.sums.get_unchecked(newest_sums) }
                .before_newest(self.skipped_sums, self.layout.nodes),
        }
    }

    /// What a Green's matrix reads of this history once the next force is pushed, but that
    /// force itself (lag 1, applied in f64: [`Self::newest`]), before it is pushed, indeed
    /// before it is known: [`Self::read`] after [`Self::push`], the same values. So the
    /// solver's one-wheelset loop takes the dot products of a step's response before the
    /// force of the step before is stored (`GreensMatrixSolver`).
    #[inline(always)]
    pub fn read_next(&self) -> HistoryRead<'_> {
        HistoryRead {
            older: self.forces.before_newest(0, self.forces.len),
            // The window the push goes to, one on: its node sums are older than the one the
            // push adds (at least a block of node sums is skipped where there are nodes).
            // SAFETY: residue < block, the length of `sums` (`new`).
            node_sums: unsafe { self.sums.get_unchecked(self.residue) }
                .before_newest(self.skipped_sums.saturating_sub(1), self.layout.nodes),
        }
    }

    /// [`HistoryLayout::near_row`] forces before the newest, oldest first: lags
    /// `near_row + 1` .. 2 (the full-rate window's but lag 1, and before them those that the
    /// kernel's leading zero taps drop).
    pub fn recent(&self) -> &[f32] {
        self.read().last(self.layout.near_row())
    }

    /// Every force of the memory but the newest ([`Self::newest`]): lags `lags` .. 2, oldest
    /// first (none for a memory of one lag).
    pub fn all(&self) -> &[f32] {
        self.read().last(self.layout.lags.max(1) - 1)
    }

    /// The hat-weighted sums of nodes `nodes` .. 1, oldest first, each times `block`: node
    /// b's is `sum_i (block - |i|) Q` at lag `near + b block + i`, |i| < block.
    pub fn node_sums(&self) -> &[f32] {
        self.read().node_sums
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

/// What a Green's matrix reads of a [`ForceHistory`] in f32 ([`ForceHistory::read`],
/// [`ForceHistory::read_next`]): all but the newest force.
#[derive(Debug, Clone, Copy)]
pub struct HistoryRead<'a> {
    /// The forces before the newest, oldest first: lags `older.len() + 1` .. 2, at least
    /// the memory's and the full-rate window's.
    older: &'a [f32],
    /// The hat-weighted sums of nodes `nodes` .. 1 ([`ForceHistory::node_sums`]).
    pub node_sums: &'a [f32],
}

impl<'a> HistoryRead<'a> {
    /// Lags `n + 1` .. 2, oldest first: the full-rate window of a row of `n` taps (at most
    /// the memory, or the full-rate row's length).
    #[inline(always)]
    pub fn last(&self, n: usize) -> &'a [f32] {
        &self.older[self.older.len() - n..]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (lags, near, block) of the tests' layouts: the default's, none asked at full rate,
    /// all at full rate, every tap a node, a memory shorter than a block, none asked at full
    /// rate and every tap a node.
    const LAYOUTS: [(usize, usize, usize); 7] = [
        (999, 100, 8),
        (999, 0, 8),
        (20, 30, 4),
        (10, 3, 1),
        (7, 0, 16),
        (999, 200, 4),
        (40, 0, 1),
    ];

    /// The full-rate windows hold the forces before the newest in order and the newest is
    /// kept in f64, and node b's sum weights the forces about lag `near + b block` by their
    /// hat, at every step; the nodes cover the memory.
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
                assert_eq!(h.newest(), step as f64);
                let recent = h.recent();
                assert_eq!(recent.len(), layout.near_row());
                assert_eq!(h.all().len(), lags.max(1) - 1);
                // Lags near_window .. 2 of the full-rate window, lags .. 2 of the memory.
                let lead = recent.len() + 1 - layout.near_window().max(1);
                for window in [&recent[lead..], h.all()] {
                    for (k, &v) in window.iter().rev().enumerate() {
                        assert_eq!(
                            v as i64,
                            force(k as i64 + 2),
                            "lag {} at step {step}",
                            k + 2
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
            assert!(layout.near >= layout.block.min(lags));
        }
    }

    /// What a history reads before a push as after it is what it reads after it: the forces
    /// from lag 2 on and the node sums, at every step of every layout (the windows' copies
    /// back to their buffers' starts included).
    #[test]
    fn a_read_before_the_push_is_the_read_after_it() {
        for (lags, near, block) in LAYOUTS {
            let layout = HistoryLayout::new(lags, near, block);
            let mut h = ForceHistory::new(layout);
            for step in 1..=1500 {
                let deviation = 1e3 * (0.37 * step as f64).sin();
                let ahead = h.read_next();
                for n in [layout.near_row(), lags.max(1) - 1] {
                    assert_eq!(ahead.last(n).len(), n);
                }
                let (older, sums) = (ahead.older.to_vec(), ahead.node_sums.to_vec());
                h.push(deviation);
                let now = h.read();
                assert_eq!(sums, now.node_sums, "{layout:?}, step {step}");
                // The read before holds one older force more.
                assert_eq!(older[1..], *now.older, "{layout:?}, step {step}");
            }
        }
    }
}
