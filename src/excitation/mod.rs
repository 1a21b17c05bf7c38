//! What the contact sees besides the motion of wheel and rail: the wheel's out-of-roundness
//! ([`wheel`]: harmonics of eq 17, flats, measured profiles) and the rail's surface
//! irregularity ([`rail`]: measured profiles, random roughness from published spectra
//! ([`roughness`]), discrete defects), both seen through the contact filter
//! ([`crate::contact::ContactFilter`]).
//!
//! Every source is turned into tables once ([`SampledProfile`]); per time step the solvers
//! read one wheel table (by the rolled arc) and the rail tables (by the track position) in a
//! [`ContactInput`], which also says which discrete defect is in contact (the ground truth
//! that monitoring pipelines are scored against). Changes mid-run are cross-faded, and a run
//! starts with the whole excitation faded in during a pre-roll, so that no sample sees a
//! defect appear at full size.

pub mod profile;
pub mod rail;
pub mod roughness;
pub mod wheel;

pub use profile::{ProfileLookup, SampledProfile};
pub use rail::{MeasuredRail, RailDefect, RailDefectKind, RailIrregularity, RailTables};
pub use roughness::{RoughnessSpec, Spectrum};
pub use wheel::{
    check_harmonic, sagitta, Flat, FlatShape, Harmonic, WheelDefects, MAX_HARMONIC_AMPLITUDE,
    MAX_HARMONIC_ORDER,
};

use crate::contact::ContactFilter;
use crate::kernel::Dispatch;
use std::f64::consts::TAU;

/// Errors of the excitation input.
#[derive(Debug, thiserror::Error)]
pub enum ExcitationError {
    #[error(transparent)]
    Range(#[from] crate::range::OutOfRange),
    #[error("{key} = {value} is out of range: allowed {range}")]
    OutOfRange {
        key: String,
        value: String,
        range: String,
    },
    #[error("CSV line {line}: {reason}")]
    Csv { line: usize, reason: String },
    #[error("profile: {0}")]
    Profile(String),
}

/// Checks `min <= value <= max`, finite, naming the key and the unit.
pub(crate) fn check_finite_range(
    key: &str,
    value: f64,
    min: f64,
    max: f64,
    unit: &str,
) -> Result<(), ExcitationError> {
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ExcitationError::OutOfRange {
            key: key.to_string(),
            value: crate::range::show(value),
            range: format!("[{min}, {max}] {unit}"),
        })
    }
}

/// Two numeric columns per line; a header line and lines starting with '#' are skipped.
fn parse_two_columns(text: &str, columns: &str) -> Result<Vec<(f64, f64)>, ExcitationError> {
    let mut out = Vec::new();
    let mut first_content = true;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let is_first = std::mem::replace(&mut first_content, false);
        let fields: Vec<&str> = t.split(',').map(str::trim).collect();
        if fields.len() != 2 {
            return Err(ExcitationError::Csv {
                line: i + 1,
                reason: format!("expected 2 fields ({columns}), found {}", fields.len()),
            });
        }
        match (fields[0].parse::<f64>(), fields[1].parse::<f64>()) {
            (Ok(a), Ok(r)) if a.is_finite() && r.is_finite() => out.push((a, r)),
            (Ok(_), Ok(_)) => {
                return Err(ExcitationError::Csv {
                    line: i + 1,
                    reason: format!("values must be finite, found '{t}'"),
                })
            }
            _ if is_first => continue, // header
            _ => {
                return Err(ExcitationError::Csv {
                    line: i + 1,
                    reason: format!("cannot read numbers from '{t}'"),
                })
            }
        }
    }
    Ok(out)
}

/// The excitation of one wheel on its rail.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Excitation {
    pub wheel: WheelDefects,
    pub rail: RailIrregularity,
}

impl Excitation {
    /// A wheel with these harmonics on a smooth rail, validated.
    pub fn new(harmonics: Vec<Harmonic>) -> Result<Self, ExcitationError> {
        Ok(Self {
            wheel: WheelDefects::harmonics(harmonics)?,
            rail: RailIrregularity::default(),
        })
    }

    /// A round wheel on a smooth rail.
    pub fn round() -> Self {
        Self::default()
    }

    /// True when wheel and rail together repeat with the wheel's revolution and the bay: no
    /// rail irregularity.
    pub fn is_periodic(&self) -> bool {
        self.rail.is_empty()
    }
}

/// A kind of discrete defect, as the ground truth names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DefectKind {
    RoundedFlat,
    NewFlat,
    Rail(RailDefectKind),
}

impl DefectKind {
    pub fn name(self) -> &'static str {
        match self {
            DefectKind::RoundedFlat => "rounded_flat",
            DefectKind::NewFlat => "new_flat",
            DefectKind::Rail(k) => k.name(),
        }
    }

    pub fn of_flat(shape: FlatShape) -> Self {
        match shape {
            FlatShape::Rounded => DefectKind::RoundedFlat,
            FlatShape::New => DefectKind::NewFlat,
        }
    }
}

/// What the contact sees at one time step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactSample {
    /// Wheel radius deviation (a new flat's centre drop) through the contact filter [m].
    pub wheel: f64,
    /// Rail surface height through the contact filter [m].
    pub rail: f64,
    /// 1 + index in `WheelDefects::flats` of the flat in contact, 0 for none.
    pub wheel_defect: u16,
    /// 1 + index in `RailIrregularity::defects` of the rail defect in contact, 0 for none.
    pub rail_defect: u16,
}

/// One step of a wheel's roll: its rolled angle and what the contact sees. It follows from
/// the wheel's kinematics alone (no force enters), so the solver's constant-speed loops work
/// out a block of steps ahead ([`ContactInput::roll_ahead`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Roll {
    /// Rolled angle within the revolution [rad], in [0, 2 pi).
    pub angle: f64,
    /// Whole revolutions before it (the unwrapped angle is `revolutions 2 pi + angle`).
    pub revolutions: f64,
    pub input: ContactSample,
}

/// Where a steady [`ContactInput`] stands, to go back to ([`ContactInput::rewind`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct RollMark {
    theta: f64,
    cursor: usize,
}

/// A wheel's tables.
#[derive(Debug, Clone)]
struct WheelTable {
    table: ProfileLookup,
    /// Flats as (start arc within the circumference, length) [m].
    flats: Vec<(f64, f64)>,
    circumference: f64,
}

impl WheelTable {
    fn new(defects: &WheelDefects, radius: f64, filter: &ContactFilter) -> Self {
        let table = defects.filtered_table(radius, |spacing| filter.weights(spacing));
        let circumference = TAU * radius;
        Self {
            table: ProfileLookup::from(&table),
            flats: defects
                .flats
                .iter()
                .map(|f| (crate::wrap::wrap(f.start, circumference), f.length))
                .collect(),
            circumference,
        }
    }

    /// The wheel's radius deviation at `arc` and the label of the flat there; `arc` within
    /// the circumference (the wheel's wrapped angle times its radius, so `[0, C]` to
    /// rounding), where the arc past a flat's start is that difference or it plus or less
    /// one turn: a compare and a select, not a `wrap` (the same labels, but within a
    /// rounding of a flat's ends).
    #[inline(always)]
    fn eval(&self, arc: f64) -> (f64, u16) {
        let c = self.circumference;
        let label = self
            .flats
            .iter()
            .position(|&(start, length)| {
                let u = arc - start;
                let u = if u < 0.0 {
                    u + c
                } else if u >= c {
                    u - c
                } else {
                    u
                };
                u < length
            })
            .map_or(0, |i| i as u16 + 1);
        (self.table.value_at(arc), label)
    }
}

/// The rail's tables and a cursor over the discrete defects (the contact point only moves
/// forward).
#[derive(Debug, Clone)]
struct RailTable {
    /// Profiles defined everywhere (measured, roughness), summed.
    continuous: Vec<ProfileLookup>,
    /// Each discrete defect's table, sorted by start.
    discrete: Vec<ProfileLookup>,
    /// For each discrete table: where it starts and ends [m] and 1 + its defect's index in
    /// `RailIrregularity::defects`.
    spans: Vec<(f64, f64, u16)>,
    /// The first discrete table that has not ended.
    cursor: usize,
}

impl RailTable {
    fn new(rail: &RailIrregularity, filter: &ContactFilter) -> Self {
        let (tables, order) = rail.tables(filter);
        let spans = tables
            .discrete
            .iter()
            .zip(&order)
            .map(|(t, &i)| (t.origin, t.end(), i as u16 + 1))
            .collect();
        Self {
            continuous: tables.continuous.iter().map(ProfileLookup::from).collect(),
            discrete: tables.discrete.iter().map(ProfileLookup::from).collect(),
            spans,
            cursor: 0,
        }
    }

    fn is_empty(&self) -> bool {
        self.continuous.is_empty() && self.discrete.is_empty()
    }

    /// Asks for the continuous tables' samples at `x` in `[from, to]` ahead of their reads
    /// (a hint; the discrete defects' tables are small).
    #[inline(always)]
    fn prefetch_span(&self, from: f64, to: f64) {
        for table in &self.continuous {
            table.prefetch_span(from, to);
        }
    }

    #[inline(always)]
    fn eval(&mut self, x: f64) -> (f64, u16) {
        if self.is_empty() {
            return (0.0, 0);
        }
        let mut h = self.continuous_at(x, crate::wrap::floor);
        let label = self.discrete_added(x, &mut h);
        (h, label)
    }

    /// The continuous tables' sum at `x` (`floor` as in [`ProfileLookup::value_at_by`]).
    #[inline(always)]
    fn continuous_at(&self, x: f64, floor: impl Fn(f64) -> f64 + Copy) -> f64 {
        // One continuous table is the common case: its value is the sum's bits.
        match self.continuous.as_slice() {
            [table] => table.value_at_by(x, floor),
            tables => tables.iter().map(|t| t.value_at_by(x, floor)).sum(),
        }
    }

    /// The discrete tables at `x` added to `h`; the label of the first that has begun.
    #[inline(always)]
    fn discrete_added(&mut self, x: f64, h: &mut f64) -> u16 {
        // Before the cursor's table begins, no table from it on has begun (they are in
        // order of their start) and the cursor stays: nothing more to do, most steps.
        match self.spans.get(self.cursor) {
            Some(&(start, ..)) if start <= x => self.discrete_at(x, h),
            _ => 0,
        }
    }

    /// The discrete tables at `x` added to `h`, the cursor moved past those that ended;
    /// the label of the first that has begun.
    #[inline(always)]
    fn discrete_at(&mut self, x: f64, h: &mut f64) -> u16 {
        let spans = &self.spans[..self.discrete.len()];
        while self.cursor < spans.len() && spans[self.cursor].1 < x {
            self.cursor += 1;
        }
        // The tables from the cursor that have begun (in order of their start).
        let mut label = 0;
        let mut k = self.cursor;
        while k < spans.len() && spans[k].0 <= x {
            *h += self.discrete[k].value_at(x);
            if label == 0 {
                label = spans[k].2;
            }
            k += 1;
        }
        label
    }
}

/// A table in use and, during a cross-fade, the one it replaces.
#[derive(Debug, Clone)]
struct Faded<T> {
    current: T,
    previous: Option<T>,
    /// Weight of the previous table, 1 -> 0 over the fade.
    remaining: f64,
}

impl<T> Faded<T> {
    fn new(current: T) -> Self {
        Self {
            current,
            previous: None,
            remaining: 0.0,
        }
    }

    fn replace(&mut self, next: T) {
        // A fade in progress is cut short: its old table goes (the step from the blend to
        // the new one is the fade's remaining fraction of their difference).
        self.previous = Some(std::mem::replace(&mut self.current, next));
        self.remaining = 1.0;
    }

    #[inline(always)]
    fn eval(&mut self, step: f64, mut f: impl FnMut(&mut T) -> (f64, u16)) -> (f64, u16) {
        let (now, label) = f(&mut self.current);
        let Some(previous) = self.previous.as_mut() else {
            return (now, label);
        };
        let (before, _) = f(previous);
        let value = (1.0 - self.remaining) * now + self.remaining * before;
        self.remaining -= step;
        if self.remaining <= 0.0 {
            self.previous = None;
        }
        (value, label)
    }
}

/// Length of the cross-fade when the wheel or rail changes mid-run [s].
pub const CHANGE_FADE_TIME: f64 = 0.05;

/// The contact's inputs over a run, sample by sample.
#[derive(Debug, Clone)]
pub struct ContactInput {
    filter: ContactFilter,
    radius: f64,
    wheel: Faded<WheelTable>,
    rail: Faded<RailTable>,
    /// Rolled angle of the wheel [rad], unwrapped (0 at t = 0).
    theta: f64,
    /// Fade step per sample of a change.
    fade_step: f64,
    /// Scale of the whole excitation during the onset (0 -> 1), and its step per sample.
    onset: f64,
    onset_step: f64,
    onset_done: f64,
}

impl ContactInput {
    /// The inputs of a wheel of radius `radius` whose rolled angle is `theta` now, for a
    /// solver of time step `dt`.
    pub fn new(
        excitation: &Excitation,
        radius: f64,
        filter: ContactFilter,
        dt: f64,
        theta: f64,
    ) -> Self {
        Self {
            wheel: Faded::new(WheelTable::new(&excitation.wheel, radius, &filter)),
            rail: Faded::new(RailTable::new(&excitation.rail, &filter)),
            filter,
            radius,
            theta,
            fade_step: dt / CHANGE_FADE_TIME,
            onset: 1.0,
            onset_step: 0.0,
            onset_done: 1.0,
        }
    }

    /// Fades the whole excitation in over the next `samples` samples (a raised cosine: no
    /// step or kink that would be an impact the wheel never had).
    pub fn fade_in(&mut self, samples: usize) {
        if samples > 0 {
            self.onset_done = 0.0;
            self.onset_step = 1.0 / samples as f64;
            self.onset = 0.0;
        }
    }

    /// A new wheel (and radius), cross-faded in.
    pub fn set_wheel(&mut self, defects: &WheelDefects, radius: f64) {
        self.radius = radius;
        self.wheel
            .replace(WheelTable::new(defects, radius, &self.filter));
    }

    /// A new rail irregularity, cross-faded in.
    pub fn set_rail(&mut self, rail: &RailIrregularity) {
        self.rail.replace(RailTable::new(rail, &self.filter));
    }

    /// Rolled angle [rad], unwrapped.
    pub fn rolled_angle(&self) -> f64 {
        self.theta
    }

    /// Sets the rolled angle (the start of the recorded run is at 0).
    pub fn set_rolled_angle(&mut self, theta: f64) {
        self.theta = theta;
    }

    /// Rolls `ds` metres further and reads the inputs at track position `x`.
    pub fn advance(&mut self, ds: f64, x: f64) -> Roll {
        self.theta += ds / self.radius;
        let (angle, revolutions) = crate::wrap::wrap_counted(self.theta, TAU);
        let arc = angle * self.radius;
        let step = self.fade_step;
        let (wheel, wheel_defect) = self.wheel.eval(step, |t| t.eval(arc));
        let (rail, rail_defect) = self.rail.eval(step, |t| t.eval(x));
        if self.onset_done < 1.0 {
            self.onset_done = (self.onset_done + self.onset_step).min(1.0);
            self.onset = 0.5 * (1.0 - (std::f64::consts::PI * self.onset_done).cos());
        }
        Roll {
            angle,
            revolutions,
            input: ContactSample {
                wheel: self.onset * wheel,
                rail: self.onset * rail,
                wheel_defect,
                rail_defect,
            },
        }
    }

    /// Whether no cross-fade and no onset is in progress, so that [`Self::roll_ahead`] may
    /// roll a block of steps.
    pub fn is_steady(&self) -> bool {
        self.wheel.previous.is_none() && self.rail.previous.is_none() && self.onset == 1.0
    }

    /// [`Self::advance`] for a block of steps of `ds` each, at the track positions
    /// `positions[k] - lag`, into `out` (the same values as step by step; the onset's scale,
    /// 1, is left out: `1 x` is exact). Only for a steady input ([`Self::is_steady`]); `d`
    /// gives the floor (the same values on every dispatch).
    #[inline(always)]
    pub fn roll_ahead<D: Dispatch>(
        &mut self,
        ds: f64,
        positions: &[f64],
        lag: f64,
        out: &mut [Roll],
        d: D,
    ) {
        debug_assert!(self.is_steady());
        debug_assert_eq!(positions.len(), out.len());
        let (radius, turn) = (self.radius, ds / self.radius);
        let (wheel, rail) = (&self.wheel.current, &mut self.rail.current);
        // Three passes over the block: the angles, the wheel's table, the rail's tables (none
        // for a smooth rail, whose zeros stay).
        let mut theta = self.theta;
        for roll in out.iter_mut() {
            theta += turn;
            let (angle, revolutions) = crate::wrap::wrap_counted_by(theta, TAU, |u| d.floor(u));
            *roll = Roll {
                angle,
                revolutions,
                input: ContactSample::default(),
            };
        }
        self.theta = theta;
        for roll in out.iter_mut() {
            (roll.input.wheel, roll.input.wheel_defect) = wheel.eval(roll.angle * radius);
        }
        if !rail.is_empty() {
            // The continuous tables in a pass of their own (nothing in it writes the table,
            // so its fields stay in registers), then the discrete ones: the bits of `eval`.
            let floor = |u| d.floor(u);
            for (&x, roll) in positions.iter().zip(&mut *out) {
                roll.input.rail = rail.continuous_at(x - lag, floor);
            }
            if !rail.discrete.is_empty() {
                for (&x, roll) in positions.iter().zip(&mut *out) {
                    roll.input.rail_defect = rail.discrete_added(x - lag, &mut roll.input.rail);
                }
            }
            // The next block's stretch of rail, as far on as this one's (at this speed).
            if let (Some(&first), Some(&last)) = (positions.first(), positions.last()) {
                let block = last - first + ds;
                rail.prefetch_span(last + ds - lag, last + block - lag);
            }
        }
    }

    /// Where a steady input stands.
    pub fn mark(&self) -> RollMark {
        RollMark {
            theta: self.theta,
            cursor: self.rail.current.cursor,
        }
    }

    /// Back to `mark`, taken of this input when it was steady (before a block rolled ahead
    /// whose steps were not all taken).
    pub fn rewind(&mut self, mark: RollMark) {
        self.theta = mark.theta;
        self.rail.current.cursor = mark.cursor;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::RunTime;

    /// A block rolled ahead gives the bits of the same steps rolled one by one, on every
    /// dispatch (a flat's label, roughness and joints in use), and a rewind to the block's
    /// start then the first steps again leave the input where those steps had.
    #[test]
    fn rolled_ahead_equals_step_by_step() {
        let mut e = Excitation::new(vec![Harmonic {
            order: 20,
            amplitude: 1e-5,
            phase: 0.3,
        }])
        .unwrap();
        e.wheel.flats.push(Flat {
            length: 0.05,
            depth: 0.3e-3,
            start: 1.0,
            shape: FlatShape::Rounded,
        });
        e.rail.roughness.push(RoughnessSpec {
            spectrum: Spectrum::Iso3095,
            seed: 3,
            offset_db: 0.0,
        });
        e.rail.defects = (0..6)
            .map(|k| RailDefect {
                kind: RailDefectKind::Joint,
                position: 0.7 + 0.9 * k as f64,
                depth: 0.5e-3,
                length: 0.4,
            })
            .collect();
        // A measured profile too: two continuous tables, one of them not repeating.
        e.rail.measured = Some(MeasuredRail {
            samples: (0..=400)
                .map(|k| (1.0 + k as f64 * 0.01, 2e-5 * (k as f64 * 0.37).sin()))
                .collect(),
            periodic: false,
        });
        let (dt, ds, radius) = (5e-5, 62.0 * 5e-5, 0.46);
        let filter = ContactFilter::None;
        let positions: Vec<f64> = (1..=2000).map(|k| k as f64 * ds).collect();
        let mut reference = ContactInput::new(&e, radius, filter, dt, 0.0);
        let stepped: Vec<Roll> = positions
            .iter()
            .map(|&x| reference.advance(ds, x - 0.5))
            .collect();
        assert!(stepped.iter().any(|r| r.input.wheel_defect == 1));
        assert!(stepped.iter().any(|r| r.input.rail_defect > 1));
        /// `positions` rolled ahead 64 at a time.
        fn in_blocks<D: Dispatch>(mut input: ContactInput, ds: f64, p: &[f64], d: D) -> Vec<Roll> {
            let mut rolls = vec![Roll::default(); p.len()];
            for (p, r) in p.chunks(64).zip(rolls.chunks_mut(64)) {
                input.roll_ahead(ds, p, 0.5, r, d);
            }
            rolls
        }
        let fresh = || ContactInput::new(&e, radius, filter, dt, 0.0);
        let mut ahead = vec![in_blocks(fresh(), ds, &positions, RunTime)];
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(avx2) = crate::kernel::Avx2::available() {
                ahead.push(in_blocks(fresh(), ds, &positions, avx2));
            }
            if let Some(avx512) = crate::kernel::Avx512::available() {
                ahead.push(in_blocks(fresh(), ds, &positions, avx512));
            }
        }
        for rolls in ahead {
            for (k, (a, b)) in rolls.iter().zip(&stepped).enumerate() {
                assert_eq!(
                    [a.angle, a.revolutions, a.input.wheel, a.input.rail].map(f64::to_bits),
                    [b.angle, b.revolutions, b.input.wheel, b.input.rail].map(f64::to_bits),
                    "step {k}"
                );
                assert_eq!(
                    (a.input.wheel_defect, a.input.rail_defect),
                    (b.input.wheel_defect, b.input.rail_defect)
                );
            }
        }
        // Rewound to the start of a block over joints, then five of its steps one by one.
        let (mut ahead, mut stepwise) = (fresh(), fresh());
        let mut scratch = vec![Roll::default(); 64];
        for block in positions.chunks(64).take(20) {
            let mark = ahead.mark();
            ahead.roll_ahead(ds, block, 0.5, &mut scratch, RunTime);
            ahead.rewind(mark);
            for &x in &block[..5] {
                ahead.advance(ds, x - 0.5);
            }
            for &x in &block[..5] {
                stepwise.advance(ds, x - 0.5);
            }
            assert_eq!(
                ahead.rolled_angle().to_bits(),
                stepwise.rolled_angle().to_bits()
            );
            assert_eq!(ahead.rail.current.cursor, stepwise.rail.current.cursor);
            // On to the block's end, both.
            for &x in &block[5..] {
                ahead.advance(ds, x - 0.5);
                stepwise.advance(ds, x - 0.5);
            }
        }
        assert!(stepwise.rail.current.cursor > 0);
    }

    #[test]
    fn onset_and_cross_fade_have_no_step() {
        let e = Excitation::new(vec![Harmonic {
            order: 3,
            amplitude: 1e-4,
            phase: 0.0,
        }])
        .unwrap();
        let dt = 5e-5;
        let mut input = ContactInput::new(&e, 0.46, ContactFilter::None, dt, 0.0);
        input.fade_in(4000);
        let ds = 62.0 * dt;
        let mut last = 0.0;
        let mut worst: f64 = 0.0;
        for n in 0..10_000 {
            if n == 6000 {
                input.set_wheel(&WheelDefects::harmonics(vec![]).unwrap(), 0.46);
            }
            let s = input.advance(ds, n as f64 * ds).input;
            worst = worst.max((s.wheel - last).abs());
            last = s.wheel;
        }
        // The steady polygon changes by at most a ds 3/R = 4e-6 m per sample.
        assert!(worst < 1e-4 * ds * 3.0 / 0.46 * 1.2, "{worst}");
        assert_eq!(last, 0.0);
    }
}
