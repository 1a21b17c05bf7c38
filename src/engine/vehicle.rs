//! The vehicle above the contacts: each wheelset's exact modal stepper (eq 19) and, as an
//! option, a bogie frame in bounce and pitch on the primary suspensions.
//!
//! The frame couples the wheelsets through their axle boxes. Its suspension forces are held
//! constant over a step and taken from the states at the start of it: an explicit coupling,
//! stable and accurate because the primary suspension is soft (frame bounce ~ 5 Hz, the
//! suspension force at the contact frequencies ~ k_p times the axle-box motion: tens of
//! newtons against kilonewtons of contact force). The FE oracle integrates the same frame
//! implicitly with everything else, so the tests check this choice.

use super::{BogieFrame, Model};
use crate::kernel::Dispatch;
use crate::wheelset::WheelsetStepper;

/// The bogie frame's state: bounce z [m] and pitch beta [rad] (positive: the front goes down)
/// with their rates.
#[derive(Debug, Clone)]
struct Frame {
    frame: BogieFrame,
    /// Position of each wheelset along the frame from its centre, positive forward [m].
    arms: Vec<f64>,
    z: f64,
    vz: f64,
    beta: f64,
    vbeta: f64,
}

impl Frame {
    /// Frame displacement and velocity above wheelset k (downwards).
    fn above(&self, k: usize) -> (f64, f64) {
        let l = self.arms[k];
        (self.z + l * self.beta, self.vz + l * self.vbeta)
    }
}

/// Every wheelset's stepper and the optional frame.
#[derive(Debug, Clone)]
pub struct Vehicle {
    pub steppers: Vec<WheelsetStepper>,
    frame: Option<Frame>,
    dt: f64,
}

impl Vehicle {
    /// At rest, under the static loads.
    pub fn new(model: &Model) -> Self {
        let dt = model.time_step();
        let n = model.axles.len();
        let centre = 0.5 * model.lag(n - 1);
        Self {
            steppers: model
                .axles
                .iter()
                .map(|a| WheelsetStepper::new(&a.wheelset, dt))
                .collect(),
            frame: model.bogie.map(|frame| Frame {
                frame,
                arms: (0..n).map(|k| centre - model.lag(k)).collect(),
                z: 0.0,
                vz: 0.0,
                beta: 0.0,
                vbeta: 0.0,
            }),
            dt,
        }
    }

    /// Whether the wheelsets carry a bogie frame (then only [`Self::advance`] steps them).
    pub fn has_frame(&self) -> bool {
        self.frame.is_some()
    }

    /// Advances every wheelset (wheel force Q0 - Q going linearly to `next_wheel_forces`)
    /// and then the frame under the suspension forces of the new state (the steppers on
    /// the loop's dispatch).
    #[inline(always)]
    pub fn advance<D: Dispatch>(&mut self, next_wheel_forces: &[f64], dispatch: D) {
        for (s, &f) in self.steppers.iter_mut().zip(next_wheel_forces) {
            s.advance_on(f, dispatch);
        }
        let Some(frame) = self.frame.as_mut() else {
            return;
        };
        let (k, c) = (frame.frame.stiffness, frame.frame.damping);
        let (mut force, mut moment) = (0.0, 0.0);
        for (i, s) in self.steppers.iter_mut().enumerate() {
            let (zf, vf) = frame.above(i);
            // Compression of the suspension pushes the axle box down and the frame up.
            let f = k * (zf - s.axle_box_displacement()) + c * (vf - s.axle_box_velocity());
            s.set_axle_box_force(f);
            force -= f;
            moment -= f * frame.arms[i];
        }
        let dt = self.dt;
        frame.vz += force / frame.frame.mass * dt;
        frame.vbeta += moment / frame.frame.pitch_inertia * dt;
        frame.z += frame.vz * dt;
        frame.beta += frame.vbeta * dt;
    }
}
