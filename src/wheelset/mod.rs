//! The elastic wheelset (eqs 10-14, 18): a free-free Timoshenko axle carrying eight rigid
//! bodies (axle boxes, wheels, brake discs), loaded by equal vertical forces on both wheels.
//!
//! Only the symmetric bending modes are excited by symmetric wheel forces, so the axle is
//! reduced to its left half with the symmetry conditions phi = 0 and V = 0 at mid-length.
//! The modes are computed twice, independently:
//! - [`fe`]: a finite-element model with exact-stiffness Timoshenko elements;
//! - [`transfer`]: the exact transfer matrix of the Timoshenko field, whose characteristic
//!   determinant vanishes at the natural frequencies.
//!
//! [`modal`] turns the modes into the wheel receptance, the Green's function h(t) of eq 18,
//! the axle-box cross Green's function and an exact recursive time stepper.

pub mod fe;
pub mod modal;
pub mod transfer;

use crate::timoshenko::BeamSection;

pub use modal::{FreeState, ModalWheelset, WheelsetStepper};

/// What a rigid body on the axle is (Fig. 2).
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BodyKind {
    AxleBox,
    Wheel,
    BrakeDisc,
}

/// A rigid body attached to the axle (Table 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub kind: BodyKind,
    /// Position e_i from the left end [m].
    pub position: f64,
    /// Mass M_i [kg].
    pub mass: f64,
    /// Mass moment of inertia J_i [kg m^2].
    pub inertia: f64,
}

/// The wheelset geometry and material.
#[derive(Debug, Clone, PartialEq)]
pub struct Wheelset {
    pub axle: BeamSection,
    /// Axle length l [m].
    pub length: f64,
    /// All bodies, sorted by position.
    pub bodies: Vec<Body>,
}

/// One symmetric mode as the wheel sees it (eq 18).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetricMode {
    /// Natural frequency [Hz].
    pub frequency_hz: f64,
    /// Modal mass M_i of eq 18 [kg]: the wheel displacement of the mode per unit modal force
    /// is 1/M_i when equal forces act on both wheels.
    pub modal_mass: f64,
    /// Axle-box over wheel displacement in this mode [-].
    pub axle_box_ratio: f64,
}

impl Wheelset {
    /// Half the total mass of the wheelset, M of eq 18 [kg].
    pub fn half_mass(&self) -> f64 {
        0.5 * (self.axle.mass_per_length * self.length
            + self.bodies.iter().map(|b| b.mass).sum::<f64>())
    }

    /// Bodies of the left half model (position <= l/2); a body exactly at mid-length is split
    /// between the two halves (half its mass; its rotation vanishes in symmetric modes).
    pub fn left_half_bodies(&self) -> Vec<Body> {
        let mid = 0.5 * self.length;
        self.bodies
            .iter()
            .filter(|b| b.position <= mid + 1e-12)
            .map(|b| {
                if (b.position - mid).abs() <= 1e-12 {
                    Body {
                        position: mid,
                        mass: 0.5 * b.mass,
                        inertia: 0.5 * b.inertia,
                        ..*b
                    }
                } else {
                    *b
                }
            })
            .collect()
    }

    /// Position of the left wheel [m].
    pub fn wheel_position(&self) -> f64 {
        self.first_of(BodyKind::Wheel)
    }

    /// Position of the left axle box [m].
    pub fn axle_box_position(&self) -> f64 {
        self.first_of(BodyKind::AxleBox)
    }

    fn first_of(&self, kind: BodyKind) -> f64 {
        self.bodies
            .iter()
            .find(|b| b.kind == kind)
            .map(|b| b.position)
            .expect("validated config has two wheels and two axle boxes")
    }
}

impl Wheelset {
    /// The modal wheelset of eq 18 from the exact transfer-matrix modes below `band_hz`.
    pub fn modal(&self, damping: f64, band_hz: f64) -> ModalWheelset {
        ModalWheelset {
            half_mass: self.half_mass(),
            modes: transfer::symmetric_modes(self, band_hz, TRANSFER_SCAN_STEP_HZ),
            damping,
        }
    }
}

/// Frequency step of the root scan of the transfer-matrix determinant [Hz]; the closest pair
/// of symmetric modes of the default wheelset is 54 Hz apart.
pub const TRANSFER_SCAN_STEP_HZ: f64 = 2.0;
