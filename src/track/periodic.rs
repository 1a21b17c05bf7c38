//! Harmonic response of the infinite periodically supported rail by Floquet waves.
//!
//! One cell runs from just left of a support to just left of the next: the support jump J
//! (V+ = V- + K_w w, M+ = M- + K_phi phi, the reaction of eq 1) followed by the field transfer
//! over the bay, Phi = T(d) J. Its four eigenvalues come in pairs lambda, 1/lambda; with the
//! damped supports two have |lambda| < 1 (waves decaying to the right) and two |lambda| > 1
//! (decaying to the left). A unit force at phase xi of cell 0 radiates the right-decaying
//! pair to the right and the left-decaying pair to the left; the 4 amplitudes follow from the
//! force jump. This is exact for the infinite track: there is no number of supports to
//! converge, and the cost per frequency is a few 4x4 operations.

use super::{SupportStiffness, Track};
use nalgebra::{Matrix4, Matrix4x2, Vector2, Vector4};
use num_complex::Complex64;

type C4 = Matrix4<Complex64>;

/// Errors of the Floquet analysis.
#[derive(Debug, thiserror::Error)]
pub enum PeriodicError {
    #[error(
        "Floquet analysis at {frequency_hz} Hz: {decaying} waves decay to the right, expected 2 \
         (undamped support?)"
    )]
    Unbalanced { frequency_hz: f64, decaying: usize },
    #[error("Floquet analysis at {frequency_hz} Hz: the wave basis is singular")]
    Singular { frequency_hz: f64 },
}

/// The Floquet waves of the track at one frequency.
#[derive(Debug, Clone)]
pub struct FloquetWaves {
    pub omega: f64,
    /// Support jump matrix J.
    jump: C4,
    /// Right-decaying eigenvectors (columns) of Phi at the cell start, and their eigenvalues.
    right: Matrix4x2<Complex64>,
    lambda_right: Vector2<Complex64>,
    /// Left-decaying eigenvectors and eigenvalues (|lambda| > 1).
    left: Matrix4x2<Complex64>,
    lambda_left: Vector2<Complex64>,
    /// State scaling s = D s_hat that makes [w, phi, M, V] commensurate (w in units of d,
    /// M in E I / d, V in E I / d^2); eigenvectors and solves work in scaled units, otherwise
    /// the w components (1e-8 of V) drown in rounding.
    scale: Vector4<f64>,
    /// LU factors of the scaled system of a point force's wave amplitudes (it does not
    /// depend on where the force is): [Psi_R | -Psi_L Lambda_L], rows divided by the scale.
    amplitude_system: nalgebra::LU<Complex64, nalgebra::U4, nalgebra::U4>,
}

/// The response to a unit downward force at phase `xi` of cell 0.
#[derive(Debug, Clone)]
pub struct PointForceResponse {
    /// State just right of the force: s(xi+).
    after_force: Vector4<Complex64>,
    /// Amplitudes of the right-decaying waves at the start of cell 1.
    right: Vector2<Complex64>,
    /// Amplitudes of the left-decaying waves at the start of cell 0.
    left: Vector2<Complex64>,
    xi: f64,
}

impl PointForceResponse {
    /// Amplitudes of the right-decaying waves at the start of cell `bay` >= 1.
    pub fn right_amplitudes(&self, waves: &FloquetWaves, bay: i64) -> Vector2<Complex64> {
        let p = (bay - 1) as i32;
        Vector2::new(
            self.right[0] * waves.lambda_right[0].powi(p),
            self.right[1] * waves.lambda_right[1].powi(p),
        )
    }

    /// Displacement at distance `r` >= 0 after the force within its cell, given the first
    /// row of T(r) (see [`displacement_row`]).
    pub fn displacement_after(&self, first_row: &[f64; 4]) -> Complex64 {
        (0..4).fold(Complex64::new(0.0, 0.0), |acc, j| {
            acc + self.after_force[j] * first_row[j]
        })
    }
}

/// The first row e1^T T of a field transfer T: what maps a state to its displacement.
pub fn displacement_row(transfer: &Matrix4<f64>) -> [f64; 4] {
    [
        transfer[(0, 0)],
        transfer[(0, 1)],
        transfer[(0, 2)],
        transfer[(0, 3)],
    ]
}

fn complex(m: &Matrix4<f64>) -> C4 {
    m.map(|v| Complex64::new(v, 0.0))
}

/// Unit downward force: the shear force drops by 1 across it (V(xi+) - V(xi-) = -1).
fn unit_force_jump() -> Vector4<Complex64> {
    Vector4::new(
        0.0.into(),
        0.0.into(),
        0.0.into(),
        Complex64::new(-1.0, 0.0),
    )
}

/// Eigenvector of `a` for the (simple) eigenvalue `lambda`: the right singular vector of
/// `a - lambda I` with the smallest singular value.
fn eigenvector(a: &C4, lambda: Complex64) -> Vector4<Complex64> {
    let shifted = a - C4::identity() * lambda;
    let svd = shifted.svd(false, true);
    let v_t = svd.v_t.expect("requested V^T");
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |acc, (i, &s)| if s < acc.1 { (i, s) } else { acc },
        );
    v_t.row(k).transpose().map(|c| c.conj())
}

impl FloquetWaves {
    pub fn new(track: &Track, omega: f64) -> Result<Self, PeriodicError> {
        let frequency_hz = omega / (2.0 * std::f64::consts::PI);
        let k: SupportStiffness = track.support.stiffness(omega);
        let mut jump = C4::identity();
        jump[(3, 0)] = k.vertical;
        jump[(2, 1)] = k.rotational;
        let phi = complex(&track.rail.field_transfer(omega, track.spacing)) * jump;
        let d = track.spacing;
        let ei = track.rail.bending_stiffness();
        let scale = Vector4::new(d, 1.0, ei / d, ei / (d * d));
        let phi_hat = C4::from_fn(|i, j| phi[(i, j)] * (scale[j] / scale[i]));
        let schur = nalgebra::Schur::new(phi_hat);
        let t = schur.unpack().1;
        let mut eig: Vec<Complex64> = (0..4).map(|i| t[(i, i)]).collect();
        eig.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
        let decaying = eig.iter().filter(|l| l.norm() < 1.0).count();
        if decaying != 2 {
            return Err(PeriodicError::Unbalanced {
                frequency_hz,
                decaying,
            });
        }
        let mut right = Matrix4x2::zeros();
        let mut left = Matrix4x2::zeros();
        let unscale = |v: Vector4<Complex64>| Vector4::from_fn(|i, _| v[i] * scale[i]);
        for i in 0..2 {
            right.set_column(i, &unscale(eigenvector(&phi_hat, eig[i])));
            left.set_column(i, &unscale(eigenvector(&phi_hat, eig[i + 2])));
        }
        let lambda_left = Vector2::new(eig[2], eig[3]);
        let mut system = C4::zeros();
        for i in 0..2 {
            system.set_column(i, &right.column(i));
            system.set_column(2 + i, &(-left.column(i) * lambda_left[i]));
        }
        for i in 0..4 {
            let s = 1.0 / scale[i];
            for j in 0..4 {
                system[(i, j)] *= s;
            }
        }
        Ok(Self {
            omega,
            jump,
            right,
            lambda_right: Vector2::new(eig[0], eig[1]),
            left,
            lambda_left,
            scale,
            amplitude_system: system.lu(),
        })
    }

    /// Response to a unit force at phase xi in [0, d) of cell 0, given the field transfers
    /// T(xi) and T(d - xi).
    pub fn point_force(
        &self,
        xi: f64,
        transfer_to_force: &Matrix4<f64>,
        transfer_to_end: &Matrix4<f64>,
    ) -> Result<PointForceResponse, PeriodicError> {
        // s(d-) = T(d - xi) [T(xi) J s(0-) + F]; s(0-) = Psi_L a; s(d-) = Psi_R b.
        // => Psi_R b - T(d) J Psi_L a = T(d - xi) F, and T(d) J Psi_L = Psi_L Lambda_L:
        // the system factored once per frequency (`amplitude_system`), its right-hand side
        // scaled as its rows are.
        let force = unit_force_jump();
        let mut rhs = complex(transfer_to_end) * force;
        for i in 0..4 {
            rhs[i] *= 1.0 / self.scale[i];
        }
        let frequency_hz = self.omega / (2.0 * std::f64::consts::PI);
        let x = self
            .amplitude_system
            .solve(&rhs)
            .ok_or(PeriodicError::Singular { frequency_hz })?;
        let right = Vector2::new(x[0], x[1]);
        let left = Vector2::new(x[2], x[3]);
        let after_force = complex(transfer_to_force) * (self.jump * (self.left * left)) + force;
        Ok(PointForceResponse {
            after_force,
            right,
            left,
            xi,
        })
    }

    /// Rail displacement at `bay * d + y` (y in [0, d)) for the source `src` in cell 0.
    /// `transfer_from_force` is T(y - xi) (used when bay = 0 and y >= xi), `transfer_in_bay`
    /// is T(y) (used otherwise).
    pub fn displacement(
        &self,
        src: &PointForceResponse,
        bay: i64,
        y: f64,
        transfer_in_bay: &Matrix4<f64>,
        transfer_from_force: Option<&Matrix4<f64>>,
    ) -> Complex64 {
        let first_row = |t: &Matrix4<f64>, s: &Vector4<Complex64>| {
            (0..4).fold(Complex64::new(0.0, 0.0), |acc, j| acc + s[j] * t[(0, j)])
        };
        if bay == 0 && y >= src.xi {
            let t = transfer_from_force.expect("T(y - xi) needed at or after the force");
            return src.displacement_after(&displacement_row(t));
        }
        let cell_start = if bay >= 1 {
            self.right * src.right_amplitudes(self, bay)
        } else {
            let amp = Vector2::new(
                src.left[0] * self.lambda_left[0].powi(bay as i32),
                src.left[1] * self.lambda_left[1].powi(bay as i32),
            );
            self.left * amp
        };
        first_row(transfer_in_bay, &(self.jump * cell_start))
    }

    /// e1^T T(y) J Psi_R: the displacement at phase y of a cell per unit amplitude of each
    /// right-decaying wave at the cell start.
    pub fn right_wave_row(&self, transfer_in_bay: &Matrix4<f64>) -> Vector2<Complex64> {
        let row = (0..4).fold(nalgebra::RowVector4::<Complex64>::zeros(), |acc, j| {
            acc + self.jump.row(j) * Complex64::new(transfer_in_bay[(0, j)], 0.0)
        });
        (row * self.right).transpose()
    }

    /// The Floquet multipliers: right-decaying pair, then left-decaying pair.
    pub fn multipliers(&self) -> [Complex64; 4] {
        [
            self.lambda_right[0],
            self.lambda_right[1],
            self.lambda_left[0],
            self.lambda_left[1],
        ]
    }
}

/// Receptances of the infinite periodic track at arbitrary points.
#[derive(Debug, Clone, Copy)]
pub struct PeriodicTrack {
    pub track: Track,
}

impl PeriodicTrack {
    pub fn new(track: Track) -> Self {
        Self { track }
    }

    /// Rail displacement at `receiver` per unit downward force at `source` [m/N]; positions
    /// along the rail in metres with a support at 0.
    pub fn receptance(
        &self,
        source: f64,
        receiver: f64,
        omega: f64,
    ) -> Result<Complex64, PeriodicError> {
        let waves = FloquetWaves::new(&self.track, omega)?;
        self.receptance_with(&waves, source, receiver)
    }

    /// As [`Self::receptance`] with the Floquet waves of this frequency already computed.
    pub fn receptance_with(
        &self,
        waves: &FloquetWaves,
        source: f64,
        receiver: f64,
    ) -> Result<Complex64, PeriodicError> {
        let d = self.track.spacing;
        let rail = &self.track.rail;
        let omega = waves.omega;
        let cell = (source / d).floor();
        let xi = source - cell * d;
        let rel = receiver - cell * d;
        let bay = (rel / d).floor();
        let y = rel - bay * d;
        let src = waves.point_force(
            xi,
            &rail.field_transfer(omega, xi),
            &rail.field_transfer(omega, d - xi),
        )?;
        let from_force = rail.field_transfer(omega, (y - xi).max(0.0));
        Ok(waves.displacement(
            &src,
            bay as i64,
            y,
            &rail.field_transfer(omega, y),
            Some(&from_force),
        ))
    }
}
