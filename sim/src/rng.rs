//! A small deterministic random number generator for simulated sensor noise.

/// xorshift64* with Box-Muller normals: reproducible from a seed, no dependencies.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// A generator from `seed` (0 is mapped to a fixed non-zero state).
    pub fn new(seed: u64) -> Self {
        Self {
            state: if seed == 0 {
                0x9E37_79B9_7F4A_7C15
            } else {
                seed
            },
            spare: None,
        }
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        let x = self.state.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_variance_and_zero_mean() {
        let mut r = Rng::new(7);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.02 && (var - 1.0).abs() < 0.02,
            "{mean} {var}"
        );
    }

    #[test]
    fn uniforms_are_xorshift64_star() {
        // The first three outputs for seed 3, computed apart from this code (a few lines of
        // Python on the published xorshift64* recurrence: shifts 12, 25, 27, multiplier
        // 0x2545F4914F6CDD1D, top 53 bits).
        let mut r = Rng::new(3);
        let expected = [7588611760556242u64, 120802386390405, 4456118828885793];
        for e in expected {
            assert_eq!(r.uniform(), e as f64 / (1u64 << 53) as f64);
        }
        // Another seed is another sequence.
        assert_ne!(Rng::new(4).uniform(), Rng::new(3).uniform());
    }
}
