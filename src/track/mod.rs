//! The ballasted track (eqs 1-9): an infinite Timoshenko rail on periodic discrete supports.
//!
//! - [`support`]: the support's dynamic stiffness (eqs 5-7) reduced to the rail's (w, phi);
//! - [`periodic`]: the receptance of the *infinite* periodic track by Floquet waves (exact: no
//!   truncation to a finite number of supports);
//! - [`fe`]: a finite track of Timoshenko elements with every support DOF, used as an
//!   independent check of the receptance and as the time-domain oracle solver;
//! - [`green`]: time-domain rail Green's functions g(x, xi, t) on a grid along the bay and the
//!   Green's matrix of the track for a speed and a sample rate (eq 20);
//! - [`history`]: the contact-force history as the Green's matrix reads it (recent forces at
//!   full rate, older ones through sums under hats about nodes a few lags apart).

pub mod fe;
pub mod green;
pub mod history;
pub mod periodic;
pub mod support;

use crate::timoshenko::BeamSection;

pub use green::{GreensMatrix, RailGreenGrid};
pub use history::{ForceHistory, HistoryLayout};
pub use periodic::PeriodicTrack;
pub use support::SupportStiffness;

/// Parameters of one periodic support (Table 2) plus the rail-foot lever arm h.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportParameters {
    pub foot_distance: f64,
    pub pad_k_longitudinal: f64,
    pub pad_k_vertical: f64,
    pub pad_k_rotational: f64,
    pub pad_c_longitudinal: f64,
    pub pad_c_vertical: f64,
    pub pad_c_rotational: f64,
    pub sleeper_mass: f64,
    pub sleeper_inertia: f64,
    pub pad_height: f64,
    pub ballast_k_longitudinal: f64,
    pub ballast_k_vertical: f64,
    pub ballast_k_rotational: f64,
    pub ballast_c_longitudinal: f64,
    pub ballast_c_vertical: f64,
    pub ballast_c_rotational: f64,
    pub ballast_mass: f64,
    pub subgrade_k_kelvin: f64,
    pub subgrade_k_maxwell: f64,
    pub subgrade_c_kelvin: f64,
    pub subgrade_c_maxwell: f64,
}

/// How the support acts on the rail: the full model of eqs 5-7, or (for analytic checks) a
/// given frequency-independent complex stiffness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SupportModel {
    Ballasted(SupportParameters),
    Fixed(SupportStiffness),
}

impl SupportModel {
    pub fn stiffness(&self, omega: f64) -> SupportStiffness {
        match self {
            SupportModel::Ballasted(p) => p.dynamic_stiffness(omega),
            SupportModel::Fixed(k) => *k,
        }
    }
}

/// The track: rail section, sleeper bay and support.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    pub rail: BeamSection,
    /// Sleeper bay d [m].
    pub spacing: f64,
    pub support: SupportModel,
}

impl Track {
    /// Pinned-pinned frequency of one bay of the Timoshenko rail [Hz]: the lower root of the
    /// Timoshenko dispersion relation at the wavenumber pi/d, where a simply supported span has
    /// its first mode (Timoshenko 1921; Mead, J Sound Vib 190 (1996) for its role as the edge of
    /// the first pass band of a beam on periodic rigid supports).
    pub fn pinned_pinned_frequency(&self) -> f64 {
        let r = &self.rail;
        let k = std::f64::consts::PI / self.spacing;
        let (ga, ei, m, ri) = (
            r.shear_stiffness(),
            r.bending_stiffness(),
            r.mass_per_length,
            r.rotary_inertia,
        );
        // (ga k^2 - m w^2)(ei k^2 + ga - ri w^2) - (ga k)^2 = 0, a quadratic in w^2.
        let a = m * ri;
        let b = -(ga * k * k * ri + m * (ei * k * k + ga));
        let c = ga * k * k * (ei * k * k + ga) - ga * ga * k * k;
        let w2 = (-b - (b * b - 4.0 * a * c).sqrt()) / (2.0 * a);
        w2.sqrt() / (2.0 * std::f64::consts::PI)
    }
}
