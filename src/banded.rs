//! Symmetric band matrices and their LDL^T factorisation, for the finite-element track
//! (real for the time integration, complex symmetric for the harmonic response).
//!
//! The track's FE matrices have a half-bandwidth of about ten once every support's DOFs are
//! numbered next to their rail node; a band LDL^T without pivoting is exact for them (the real
//! matrices are positive definite, the complex ones are dynamic stiffnesses with damping) and
//! its solve is allocation-free, which the time-stepping loop needs.

use nalgebra::ComplexField;

/// A symmetric matrix stored as its lower band: `band[i * (bw + 1) + k]` is entry (i, i - k).
#[derive(Debug, Clone)]
pub struct SymmetricBand<T> {
    n: usize,
    bw: usize,
    band: Vec<T>,
}

/// Raised when a pivot vanishes (the matrix is singular or not factorisable without pivoting).
#[derive(Debug, thiserror::Error)]
#[error("band LDL^T: zero pivot at row {row} of {n}")]
pub struct SingularPivot {
    pub row: usize,
    pub n: usize,
}

impl<T: ComplexField<RealField = f64> + Copy> SymmetricBand<T> {
    /// An n x n zero matrix with half-bandwidth `bw`.
    pub fn zeros(n: usize, bw: usize) -> Self {
        Self {
            n,
            bw,
            band: vec![T::zero(); n * (bw + 1)],
        }
    }

    pub fn size(&self) -> usize {
        self.n
    }

    /// Adds `value` to entry (i, j) (and so to (j, i)). Panics outside the band.
    pub fn add(&mut self, i: usize, j: usize, value: T) {
        let (r, c) = if i >= j { (i, j) } else { (j, i) };
        let k = r - c;
        assert!(
            k <= self.bw,
            "entry ({i}, {j}) outside half-bandwidth {}",
            self.bw
        );
        self.band[r * (self.bw + 1) + k] += value;
    }

    pub fn get(&self, i: usize, j: usize) -> T {
        let (r, c) = if i >= j { (i, j) } else { (j, i) };
        let k = r - c;
        if k > self.bw {
            T::zero()
        } else {
            self.band[r * (self.bw + 1) + k]
        }
    }

    /// y = A x.
    pub fn mul_vec(&self, x: &[T], y: &mut [T]) {
        for v in y.iter_mut() {
            *v = T::zero();
        }
        for i in 0..self.n {
            let row = &self.band[i * (self.bw + 1)..(i + 1) * (self.bw + 1)];
            y[i] += row[0] * x[i];
            for k in 1..=self.bw.min(i) {
                y[i] += row[k] * x[i - k];
                y[i - k] += row[k] * x[i];
            }
        }
    }

    /// LDL^T factorisation in place of a copy.
    pub fn factor(&self) -> Result<BandLdl<T>, SingularPivot> {
        let (n, bw) = (self.n, self.bw);
        let stride = bw + 1;
        // l[i*stride + k] = L(i, i-k) for k >= 1, d[i] = D(i).
        let mut l = self.band.clone();
        let mut d = vec![T::zero(); n];
        let scale = self
            .band
            .iter()
            .step_by(stride)
            .map(|v| v.modulus())
            .fold(0.0, f64::max);
        for i in 0..n {
            // Row i: for j = i-k (k = bw..1): L(i,j) = (A(i,j) - sum_{p<j} L(i,p) D(p) L(j,p)) / D(j)
            let kmax = bw.min(i);
            for k in (1..=kmax).rev() {
                let j = i - k;
                let mut s = l[i * stride + k];
                // p runs over columns < j within both bands: p = j - q, q >= 1, and i - p <= bw.
                let qmax = bw.min(j).min(bw - k);
                for q in 1..=qmax {
                    let p = j - q;
                    s -= l[i * stride + (i - p)] * d[p] * l[j * stride + q];
                }
                l[i * stride + k] = s / d[j];
            }
            let mut s = l[i * stride];
            for k in 1..=kmax {
                let p = i - k;
                let lip = l[i * stride + k];
                s -= lip * lip * d[p];
            }
            if s.modulus() <= scale * 1e-14 {
                return Err(SingularPivot { row: i, n });
            }
            d[i] = s;
            l[i * stride] = T::one();
        }
        Ok(BandLdl { n, bw, l, d })
    }
}

/// The factors of [`SymmetricBand::factor`].
#[derive(Debug, Clone)]
pub struct BandLdl<T> {
    n: usize,
    bw: usize,
    l: Vec<T>,
    d: Vec<T>,
}

impl<T: ComplexField<RealField = f64> + Copy> BandLdl<T> {
    /// Solves A x = b in place (b becomes x).
    pub fn solve_in_place(&self, b: &mut [T]) {
        let (n, bw) = (self.n, self.bw);
        let stride = bw + 1;
        for i in 0..n {
            let mut s = b[i];
            for k in 1..=bw.min(i) {
                s -= self.l[i * stride + k] * b[i - k];
            }
            b[i] = s;
        }
        for (x, d) in b.iter_mut().zip(&self.d) {
            *x /= *d;
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in 1..=bw.min(n - 1 - i) {
                s -= self.l[(i + k) * stride + k] * b[i + k];
            }
            b[i] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_complex::Complex64;

    #[test]
    fn solves_a_random_band_system() {
        let n = 40;
        let bw = 5;
        let mut a = SymmetricBand::<f64>::zeros(n, bw);
        let mut seed = 1u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for i in 0..n {
            a.add(i, i, 10.0);
            for k in 1..=bw.min(i) {
                a.add(i, i - k, rnd());
            }
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut b = vec![0.0; n];
        a.mul_vec(&x, &mut b);
        a.factor().unwrap().solve_in_place(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn solves_a_complex_symmetric_system() {
        let n = 30;
        let bw = 3;
        let mut a = SymmetricBand::<Complex64>::zeros(n, bw);
        for i in 0..n {
            a.add(i, i, Complex64::new(4.0, 1.0));
            if i >= 1 {
                a.add(i, i - 1, Complex64::new(-1.0, 0.3));
            }
            if i >= 3 {
                a.add(i, i - 3, Complex64::new(0.5, -0.2));
            }
        }
        let x: Vec<Complex64> = (0..n).map(|i| Complex64::new(i as f64, 1.0)).collect();
        let mut b = vec![Complex64::new(0.0, 0.0); n];
        a.mul_vec(&x, &mut b);
        a.factor().unwrap().solve_in_place(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).norm() < 1e-11);
        }
    }
}
