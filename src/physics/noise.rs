//! The deterministic random stream of the simulated sensors (docs/sensing.md
//! "The simulated unit"): a counter-based generator, so that the noise of
//! sample n of instance i is a pure function of (seed_i, n) and the CPU
//! reference and the WGSL twin (shaders/noise.wgsl) draw the very same numbers
//! in any order, with no generator state to carry between dispatches.

use crate::physics::real::Real;

/// PCG hash (O'Neill's permuted congruential output of one LCG step), the
/// integer hash both sides share bit for bit.
#[inline]
pub fn pcg_hash(x: u32) -> u32 {
    let state = x.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// Uniform in (0, 1), never 0 or 1: the top 23 bits of the hash of (seed,
/// counter) as an odd multiple of 2^-24, exact in f32.
#[inline]
pub fn uniform01<T: Real>(seed: u32, counter: u32) -> T {
    let h = pcg_hash(seed ^ pcg_hash(counter));
    T::c(((h >> 9) as f64 + 0.5) / 8_388_608.0)
}

/// Standard normal from (seed, counter) by Box-Muller on two uniforms of the
/// stream (counters 2n and 2n + 1).
#[inline]
pub fn gaussian<T: Real>(seed: u32, counter: u32) -> T {
    let u1: T = uniform01(seed, counter.wrapping_mul(2));
    let u2: T = uniform01(seed, counter.wrapping_mul(2).wrapping_add(1));
    (T::c(-2.0) * u1.ln()).sqrt() * (T::two_pi() * u2).cos()
}

/// The seed of instance `index` of a study with seed `study_seed`.
pub fn instance_seed(study_seed: u64, index: usize) -> u32 {
    let lo = study_seed as u32;
    let hi = (study_seed >> 32) as u32;
    pcg_hash(pcg_hash(lo ^ pcg_hash(hi)) ^ (index as u32).wrapping_mul(0x9E37_79B9))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_is_standard_normal() {
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|k| gaussian::<f64>(instance_seed(7, 3), k)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.04, "variance {var}");
        // Instances draw different streams.
        assert_ne!(gaussian::<f64>(instance_seed(7, 3), 0), gaussian::<f64>(instance_seed(7, 4), 0));
    }

    #[test]
    fn f32_and_f64_draw_the_same_numbers() {
        for k in 0..1000 {
            let s = instance_seed(1, k as usize);
            let (a, b) = (gaussian::<f32>(s, k), gaussian::<f64>(s, k));
            assert!((a as f64 - b).abs() < 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }
}
