//! The scalar type of the CPU reference: generic over f32 and f64 so that a
//! GPU/CPU disagreement can be told apart as precision (f32 vs f64) or logic.

use nalgebra::RealField;

/// A floating-point scalar the physics is written over (f32 or f64).
pub trait Real: RealField + Copy + Default + std::fmt::Debug {
    /// Converts a data-file value (always f64) to this scalar type.
    fn c(x: f64) -> Self;
    /// Converts back to f64 for outputs.
    fn f64(self) -> f64;
    /// Whether the value is finite (neither NaN nor infinite).
    fn finite(self) -> bool;
    /// Whether the integrator's state updates carry a compensation term
    /// (rigid_body.rs `compensated_add`): in f32, a state of order 1 plus an
    /// increment of order 1e-3 loses the increment's low bits at every step,
    /// and over 10^4 steps that, not the forces, is what set the GPU's
    /// residual chi2 apart from f64 (docs/model.md "Integration"). In f64
    /// the plain update is kept, so its results stay what they were.
    const COMPENSATED: bool;
}

impl Real for f32 {
    const COMPENSATED: bool = true;
    #[inline(always)]
    fn c(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
}

impl Real for f64 {
    const COMPENSATED: bool = false;
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
}
