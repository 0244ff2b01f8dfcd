//! The project's one seeded generator: SplitMix64 with uniform and Gaussian samples, so that
//! every simulation run and every random test case is reproducible from its seed.
//!
//! `no_std` and without allocation: the simulated arm draws its sensor noise from it inside
//! the 500 Hz cycle. The normal samples go through `libm`, so a seed gives the same numbers
//! on the host and on the embedded target.
#![no_std]

/// SplitMix64 (Steele, Lea and Flood, 2014): 64 bits of state, period 2^64.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rng(u64);

/// The golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

impl Rng {
    /// A generator from a seed.
    pub const fn new(seed: u64) -> Self {
        Self(seed ^ GAMMA)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)` (53 random bits).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    /// Standard normal (Box-Muller, one sample per two uniforms).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(0.0, 1.0);
        let u2 = self.uniform(0.0, 1.0);
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(core::f64::consts::TAU * u2)
    }
}

#[cfg(test)]
mod tests {
    use super::Rng;

    /// The first outputs of SplitMix64 from state 0, as published with the reference C
    /// implementation (Vigna's `splitmix64.c`): the state is `seed ^ GAMMA`, so seed GAMMA.
    #[test]
    fn the_outputs_are_the_reference_splitmix64() {
        let mut r = Rng::new(super::GAMMA);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn rng_is_reproducible_and_uniform_enough() {
        let (mut a, mut b) = (Rng::new(3), Rng::new(3));
        assert!((0..100).all(|_| a.next_u64() == b.next_u64()));
        assert_ne!(Rng::new(3).next_u64(), Rng::new(4).next_u64());
        let mut r = Rng::new(9);
        let n = 100_000;
        let (mut sum, mut inside) = (0.0, true);
        for _ in 0..n {
            let x = r.uniform(-1.0, 3.0);
            inside &= (-1.0..3.0).contains(&x);
            sum += x;
        }
        assert!(inside);
        let mean = sum / n as f64;
        assert!((mean - 1.0).abs() < 0.02, "{mean}");
        let (mut m, mut v) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.normal();
            m += z / n as f64;
            v += z * z / n as f64;
        }
        assert!(m.abs() < 0.02 && (v - 1.0).abs() < 0.02, "{m} {v}");
    }
}
