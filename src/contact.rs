//! Nonlinear Hertz contact with loss of contact (eq 15): Q = C_H z_delta^(3/2) for
//! z_delta > 0, Q = 0 otherwise.

/// The Hertz law of eq 15.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzContact {
    /// C_H [N/m^1.5].
    pub constant: f64,
}

/// Hertz constant (4/3) E* sqrt(R_e) for two bodies of the same material (Johnson, Contact
/// Mechanics, 1985, eq 4.22 with the equivalent radius R_e = sqrt(R_1 R_2) of two crossed
/// cylinders; ellipticity correction omitted, below 0.5 % for R_1/R_2 < 2).
pub fn hertz_constant(
    youngs_modulus: f64,
    poisson: f64,
    wheel_radius: f64,
    rail_head_radius: f64,
) -> f64 {
    let e_star = youngs_modulus / (2.0 * (1.0 - poisson * poisson));
    let r_e = (wheel_radius * rail_head_radius).sqrt();
    4.0 / 3.0 * e_star * r_e.sqrt()
}

impl HertzContact {
    /// Contact force at the deflection z_delta [N].
    pub fn force(&self, deflection: f64) -> f64 {
        if deflection > 0.0 {
            self.constant * deflection * deflection.sqrt()
        } else {
            0.0
        }
    }

    /// Deflection under the force Q, the inverse of eq 15 [m].
    pub fn deflection(&self, force: f64) -> f64 {
        (force.max(0.0) / self.constant).powf(2.0 / 3.0)
    }

    /// Linearised contact stiffness dQ/dz_delta at the force Q [N/m].
    pub fn stiffness(&self, force: f64) -> f64 {
        1.5 * self.constant.powf(2.0 / 3.0) * force.max(0.0).powf(1.0 / 3.0)
    }

    /// Solves the implicit step of eq 21: the deflection is `z_delta = free - compliance Q`
    /// (the part of wheel and rail motion that does not depend on the current force, and the
    /// combined current-step compliance of wheel and rail, > 0) and Q follows eq 15.
    /// `guess` is a starting deflection (the previous step's). Returns (Q, z_delta).
    pub fn solve_step(&self, free: f64, compliance: f64, guess: f64) -> (f64, f64) {
        let (q, d, _) = self.solve_step_from_root(free, compliance, guess.max(0.0).sqrt());
        (q, d)
    }

    /// [`Self::solve_step`] from a guess of sqrt(z_delta) (the solver extrapolates it from
    /// the last two steps); returns (Q, z_delta, sqrt(z_delta)) (the root 0 out of contact).
    #[inline(always)]
    pub fn solve_step_from_root(
        &self,
        free: f64,
        compliance: f64,
        root_guess: f64,
    ) -> (f64, f64, f64) {
        if free <= 0.0 {
            return (0.0, free, 0.0);
        }
        // In s = sqrt(z_delta): h(s) = s^2 (1 + compliance C_H s) - free, increasing and
        // convex for s > 0, with its root in (0, sqrt(free)]; a polynomial, so no square root
        // per iteration.
        let c = compliance * self.constant;
        let guess_usable = root_guess > 0.0 && root_guess * root_guess <= free;
        if guess_usable {
            if let Some(s) = one_step_root(c, free, root_guess) {
                let d = s * s;
                return (self.constant * d * s, d, s);
            }
        }
        // From a guess further off: Halley's iteration (one division, like Newton's; cubic),
        // Newton's steps while Halley's denominator is not safely positive, until a step is
        // below 1e-4 s (the root then within ~1e-12 s).
        let mut s = if guess_usable {
            root_guess
        } else {
            upper_root(free)
        };
        for _ in 0..60 {
            let h = s * s * (1.0 + c * s) - free;
            let slope = s * (2.0 + 3.0 * c * s);
            let curvature = 2.0 + 6.0 * c * s;
            let halley = slope * slope - 0.5 * h * curvature;
            let step = if halley > 0.5 * slope * slope {
                h * slope / halley
            } else {
                h / slope
            };
            s -= step;
            if step.abs() <= 1e-4 * s {
                break;
            }
        }
        let d = s * s;
        (self.constant * d * s, d, s)
    }
}

/// The root of h(s) = s^2 (1 + c s) - free from a guess g near it, in one step: with the
/// Newton step t = h(g) / h'(g), the root is g - t - a t^2 - b t^3 + O(t^4) (the inverse
/// series of the cubic about g; a = h'' / 2 h', b = 2 a^2 - h''' / 6 h'), within
/// K (t / g)^4 g of it, K = 0.64 at c s = 0, 0.86 at c s = 0.14 (the largest the runs here
/// reach), 3.4 as c s grows without bound: where |t| = [`ONE_STEP_REACH`] g that is 9e-9 g,
/// the force within 3e-8 of itself (the f32 force history keeps 6e-8), 1e-7 at worst (unit
/// test `one_step_root_is_the_root_within_its_reach`). Its one division, 1 / h'(g), needs
/// the guess alone, not the step's free deflection, so it is off the chain from one step's
/// force to the next, where each of Halley's iterations has its division (1.18 iterations
/// per step at 62 m/s from the solver's extrapolated guess, 1.97 under ISO 3095 roughness).
/// `None` for a guess further off (then Halley's iteration).
#[inline(always)]
fn one_step_root(c: f64, free: f64, g: f64) -> Option<f64> {
    let reciprocal_slope = 1.0 / (g * (2.0 + 3.0 * c * g));
    let a = (1.0 + 3.0 * c * g) * reciprocal_slope;
    let b = 2.0 * a * a - c * reciprocal_slope;
    let t = (g * g * (1.0 + c * g) - free) * reciprocal_slope;
    if t.abs() <= ONE_STEP_REACH * g {
        Some(g - t * (1.0 + t * (a + t * b)))
    } else {
        None
    }
}

/// The largest Newton step, relative to the guess, that [`one_step_root`] takes.
const ONE_STEP_REACH: f64 = 1e-2;

/// sqrt(free), the root's upper bound: the first guess where the caller's is unusable (at
/// the start, after a loss of contact). Out of line and cold, so that the hot path branches
/// over it instead of computing the square root every step and selecting (a select would
/// put the square root's latency on the chain from one step's force to the next).
#[cold]
#[inline(never)]
fn upper_root(free: f64) -> f64 {
    free.sqrt()
}

/// Semi-axis of the Hertz contact ellipse along the rail [m] under the load `load` [N]:
/// for a wheel of rolling radius R_x on a rail crown of transverse radius R_y, with the
/// equivalent radius R_e = sqrt(R_x R_y) and the static deflection delta = (Q / C_H)^(2/3),
/// the mean semi-axis is c = sqrt(R_e delta) and the ellipse's aspect ratio is about
/// a/b = (R_x / R_y)^(2/3) (Johnson, Contact Mechanics, 1985, eqs 4.22-4.33), so
/// a = c (R_x / R_y)^(1/3). 6.4 mm at 70 kN for the default wheel and rail.
pub fn patch_half_length(
    hertz_constant: f64,
    load: f64,
    wheel_radius: f64,
    rail_crown_radius: f64,
) -> f64 {
    let delta = (load.max(0.0) / hertz_constant).powf(2.0 / 3.0);
    let r_e = (wheel_radius * rail_crown_radius).sqrt();
    (r_e * delta).sqrt() * (wheel_radius / rail_crown_radius).powf(1.0 / 3.0)
}

/// The contact filter: the Hertz patch averages the combined irregularity over its length,
/// so wavelengths shorter than the patch reach the contact attenuated.
///
/// `Hertz` weights the irregularity with the Hertz pressure distribution along the patch,
/// `p(xi) ~ sqrt(1 - xi^2 / a^2)`, the one-dimensional averaging of Remington (J. Acoust. Soc.
/// Am. 81 (1987) 1805-1823); its amplitude response to a wavenumber k is the analytic
/// `H(k) = 2 J1(k a) / (k a)` (-3 dB at k a = 1.62: a wavelength of 3.9 a, 25 mm here).
/// The patch is that of the static load (the filter is linear, as in the rolling-noise
/// models); Ford & Thompson's 2-D models (J. Sound Vib. 291 (2006)) attenuate the short waves
/// further because roughness is not fully correlated across the rail head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactFilter {
    /// Point contact: the irregularity at the contact point.
    None,
    /// Pressure-weighted averaging over the patch of semi-length `half_length` [m].
    Hertz { half_length: f64 },
}

impl ContactFilter {
    /// Discrete weights (odd count, summing to 1) for a table of spacing `spacing` [m].
    pub fn weights(&self, spacing: f64) -> Vec<f64> {
        match *self {
            ContactFilter::None => vec![1.0],
            ContactFilter::Hertz { half_length } => {
                let half = (half_length / spacing).floor() as usize;
                if half == 0 {
                    return vec![1.0];
                }
                let w: Vec<f64> = (0..=2 * half)
                    .map(|i| {
                        let xi = (i as f64 - half as f64) * spacing / half_length;
                        (1.0 - xi * xi).max(0.0).sqrt()
                    })
                    .collect();
                let total: f64 = w.iter().sum();
                w.into_iter().map(|v| v / total).collect()
            }
        }
    }

    /// Amplitude response to wavenumber `k` [rad/m]: 2 J1(k a)/(k a), 1 for point contact.
    pub fn attenuation(&self, k: f64) -> f64 {
        match *self {
            ContactFilter::None => 1.0,
            ContactFilter::Hertz { half_length } => {
                let x = k * half_length;
                if x.abs() < 1e-8 {
                    1.0
                } else {
                    2.0 * bessel_j1(x) / x
                }
            }
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            ContactFilter::None => "none",
            ContactFilter::Hertz { .. } => "hertz",
        }
    }
}

/// Bessel function J1 by its power series (accurate to 1e-10 for |x| <= 25).
pub fn bessel_j1(x: f64) -> f64 {
    let half = 0.5 * x;
    let mut term = half;
    let mut sum = term;
    for m in 1..80 {
        term *= -half * half / (m as f64 * (m + 1) as f64);
        sum += term;
        if term.abs() < 1e-17 * sum.abs().max(1e-300) {
            break;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default C_H of config/default.toml is Hertz theory for steel on steel with a
    /// 0.46 m wheel and a 0.30 m rail crown.
    #[test]
    fn default_hertz_constant_follows_from_hertz_theory() {
        let c = crate::config::Config::paper_default();
        let expected = hertz_constant(210e9, 0.3, 0.46, 0.30);
        assert!(
            (c.contact.hertz_constant - expected).abs() < 2e-3 * expected,
            "{expected}"
        );
    }

    #[test]
    fn implicit_step_satisfies_both_equations() {
        let h = HertzContact { constant: 9.38e10 };
        for (free, compliance) in [(1e-4, 1e-9), (2e-4, 3e-10), (1e-7, 1e-8), (5e-5, 0.0)] {
            let (q, d) = h.solve_step(free, compliance, 0.0);
            assert!((d - (free - compliance * q)).abs() < 1e-14);
            assert!((q - h.force(d)).abs() < 1e-9 * q.max(1.0));
            // From a guess left or right of the root, near or far: the same root to 1e-11
            // (the stopping rule leaves ~1e-12 in sqrt(z_delta), twice that in z_delta).
            for guess in [
                0.01 * d,
                0.9 * d,
                0.999_999 * d,
                1.000_001 * d,
                1.1 * d,
                free,
            ] {
                let (qg, dg) = h.solve_step(free, compliance, guess);
                assert!(
                    (dg - d).abs() <= 1e-11 * d,
                    "guess {guess:e}: {dg:e} vs {d:e}"
                );
                assert!((qg - q).abs() <= 2e-11 * q.max(1.0), "guess {guess:e}");
                // The pair still satisfies both equations (the step's and Hertz's).
                assert!((dg - (free - compliance * qg)).abs() <= 1e-11 * d);
            }
        }
        assert_eq!(h.solve_step(-1e-6, 1e-9, 0.0).0, 0.0);
        // The linearised stiffness at 70 kN: 1.5 C_H^(2/3) Q^(1/3) = 1.28 GN/m.
        let k = h.stiffness(70e3);
        assert!((k - 1.28e9).abs() < 0.01e9, "{k}");
    }

    /// The one-step root against the root converged by Newton's iteration, for c s from 0
    /// (no compliance) to 2 (the runs measured here stay below 0.14) and guesses on both
    /// sides: within the bound its doc states wherever it takes the step (without the t^3
    /// term of the series it would be ~4e-7 s at the reach), the force as close to the
    /// converged one, and the solve as precise where the guess is too far off for one step
    /// (Halley's iteration then).
    #[test]
    fn one_step_root_is_the_root_within_its_reach() {
        let h = HertzContact { constant: 9.38e10 };
        let free: f64 = 1e-4;
        for x in [0.0f64, 0.05, 0.14, 0.5, 2.0] {
            // c s = x at the root: s^2 (1 + x) = free.
            let root = (free / (1.0 + x)).sqrt();
            let c = x / root;
            let compliance = c / h.constant;
            let mut exact = root;
            for _ in 0..8 {
                let g = exact;
                exact -= (g * g * (1.0 + c * g) - free) / (g * (2.0 + 3.0 * c * g));
            }
            let exact_force = h.constant * exact.powi(3);
            let mut one_step = 0;
            for k in -30..=30 {
                let guess = exact * (1.0 + 4e-4 * k as f64);
                // K (t / g)^4 at the reach, K = 0.86 up to c s = 0.14 and 3.4 beyond (the
                // doc's figures, from the series evaluated in 60-digit decimals).
                let bound = if x <= 0.14 { 9e-9 } else { 3.5e-8 };
                if let Some(s) = one_step_root(c, free, guess) {
                    one_step += 1;
                    assert!(
                        (s - exact).abs() <= bound * exact,
                        "c s {x}, guess {guess:e}"
                    );
                }
                let (q, _, _) = h.solve_step_from_root(free, compliance, guess);
                let error = (q - exact_force).abs() / exact_force;
                assert!(error <= 3.0 * bound + 1e-15, "c s {x}, {k}: {error:e}");
            }
            // Guesses within 0.8 % take the one step, those 1.2 % off do not.
            assert!((41..61).contains(&one_step), "c s {x}: {one_step} of 61");
        }
    }

    /// The patch of the default wheel (R 0.458 m) on a 0.30 m crown at 70 kN: from the
    /// Hertz formulas written out (E* = 3 C_H / (4 sqrt(R_e)), c^3 = 3 Q R_e / (4 E*)).
    #[test]
    fn patch_half_length_follows_hertz() {
        let (c_h, q, rx, ry): (f64, f64, f64, f64) = (9.38e10, 70e3, 0.45836624, 0.30);
        let r_e = (rx * ry).sqrt();
        let e_star = 3.0 * c_h / (4.0 * r_e.sqrt());
        let c = (3.0 * q * r_e / (4.0 * e_star)).powf(1.0 / 3.0);
        let a = c * (rx / ry).powf(1.0 / 3.0);
        let got = patch_half_length(c_h, q, rx, ry);
        assert!((got - a).abs() < 1e-12, "{got} vs {a}");
        assert!((got - 6.4e-3).abs() < 0.1e-3, "{got}");
    }

    /// The discrete filter on a sampled cosine has the analytic response 2 J1(ka)/(ka)
    /// (J1 checked against tabulated values: J1(1) = 0.4400505857, J1(3.8317) = 0, Abramowitz
    /// & Stegun table 9.1).
    #[test]
    fn filter_matches_its_analytic_attenuation() {
        assert!((bessel_j1(1.0) - 0.440_050_585_7).abs() < 1e-9);
        assert!(bessel_j1(3.831_705_970_2).abs() < 1e-9);
        let a = 6.4e-3;
        let f = ContactFilter::Hertz { half_length: a };
        let spacing = 0.05e-3;
        let w = f.weights(spacing);
        for lambda in [0.1, 0.04, 0.02, 0.01, 0.006] {
            let k = 2.0 * std::f64::consts::PI / lambda;
            let half = w.len() / 2;
            let filtered: f64 = w
                .iter()
                .enumerate()
                .map(|(i, wi)| wi * (k * (i as f64 - half as f64) * spacing).cos())
                .sum();
            let analytic = f.attenuation(k);
            assert!(
                (filtered - analytic).abs() < 2e-3,
                "{lambda} m: {filtered} vs {analytic}"
            );
        }
        assert!(f.attenuation(2.0 * std::f64::consts::PI / 0.01).abs() < 0.2);
        assert_eq!(ContactFilter::None.weights(1e-3), vec![1.0]);
    }
}
