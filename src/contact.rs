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
        if free <= 0.0 {
            return (0.0, free);
        }
        // g(d) = d + compliance C_H d^1.5 - free: increasing and convex on [0, free], with
        // its root in (0, free]. Newton from the right of the root converges monotonically.
        let c = compliance * self.constant;
        let g = |d: f64| d + c * d * d.sqrt() - free;
        let mut d = if guess > 0.0 && guess <= free && g(guess) >= 0.0 {
            guess
        } else {
            free
        };
        for _ in 0..60 {
            let gd = g(d);
            let step = gd / (1.0 + 1.5 * c * d.sqrt());
            d -= step;
            if step.abs() <= 1e-15 * free {
                break;
            }
        }
        let d = d.max(0.0);
        (self.force(d), d)
    }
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
        }
        assert_eq!(h.solve_step(-1e-6, 1e-9, 0.0).0, 0.0);
        // The linearised stiffness at 70 kN: 1.5 C_H^(2/3) Q^(1/3) = 1.28 GN/m.
        let k = h.stiffness(70e3);
        assert!((k - 1.28e9).abs() < 0.01e9, "{k}");
    }
}
