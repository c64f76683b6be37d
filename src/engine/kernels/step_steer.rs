//! The step-steer kernel (shaders/step_steer.wgsl): the full model on dry
//! pavement, speed controller and smoothed steering step, steady-state means
//! over the last window; CPU mirror simulation/step_steer.rs `run_step_steer`.

use crate::engine::gpu::slice_traces;
use crate::engine::job::{KernelJob, Launch};
use crate::engine::kernels::Kernel;
use crate::engine::layout::{gpu_twin, GpuTraceSample, GpuVehicle, STATUS_DIVERGED, STATUS_ROLLED_OVER};
use crate::io::VehicleFile;
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::simulation::soil_trip::{Integration, TraceRow};
use crate::simulation::step_steer::{run_step_steer, SteerOutcome, StepSteer};
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

/// Step-steer maneuvers of the full model on dry pavement (one t_end for all).
#[derive(Clone, Debug)]
pub struct SteerBatch {
    pub vehicle: VehicleFile,
    pub integ: Integration,
    pub maneuvers: Vec<StepSteer>,
    /// Return every maneuver's sampled trace too.
    pub trace: bool,
}

/// Outcomes of a step-steer batch, in maneuver order, and their traces (when asked).
#[derive(Clone, Debug)]
pub struct SteerResult {
    pub outcomes: Vec<SteerOutcome>,
    pub traces: Vec<Vec<TraceRow>>,
}

gpu_twin! {
    /// Twin of WGSL `SteerParams`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuSteerParams as "SteerParams" {
        pub speed: f32,
        pub steer_input: f32,
        pub steer_start: f32,
        pub steer_end: f32,
        pub window_start: f32,
        /// -1: no trace.
        pub trace_slot: i32,
        pub pad1: f32,
        pub pad2: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `SteerOutcome`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuSteerOutcome as "SteerOutcome" {
        pub status: u32,
        pub step: u32,
        pub sum_yaw_rate: f32,
        pub sum_ay: f32,
        pub sum_ay_ground: f32,
        pub sum_speed: f32,
        pub n_window: u32,
        pub spun_out: u32,
        pub max_sideslip: f32,
        pub phi_max: f32,
        pub pad0: f32,
        pub pad1: f32,
    }
}

impl SteerBatch {
    /// The integration settings the kernel runs: the batch's, up to the maneuvers' end.
    fn kernel_integration(&self) -> Integration {
        let t_end = self.maneuvers.iter().map(|m| m.t_end_s).fold(0.0, f64::max);
        Integration { t_end_s: t_end, ..self.integ }
    }
}

impl KernelJob for SteerBatch {
    type Params = GpuSteerParams;
    type Outcome = GpuSteerOutcome;
    type Output = SteerResult;
    const KERNEL: Kernel = Kernel::StepSteer;

    fn check(&self) -> anyhow::Result<()> {
        for m in &self.maneuvers {
            m.validate().map_err(|e| anyhow::anyhow!("step steer: {e}"))?;
        }
        Ok(())
    }

    fn launch(&self) -> Result<Launch<GpuSteerParams, GpuSteerOutcome>, String> {
        let integ = self.kernel_integration();
        if self.maneuvers.iter().any(|m| (m.t_end_s - integ.t_end_s).abs() > 1e-12) {
            return Err("a GPU step-steer batch needs one t_end for all maneuvers".into());
        }
        let vp = VehicleParams::<f32>::from_file(&self.vehicle);
        let params = self
            .maneuvers
            .iter()
            .enumerate()
            .map(|(i, m)| GpuSteerParams {
                speed: m.speed_mps as f32,
                steer_input: m.steer_deg.to_radians() as f32,
                steer_start: m.steer_start_s as f32,
                steer_end: (m.steer_start_s + m.steer_ramp_s) as f32,
                window_start: (m.t_end_s - m.ss_window_s) as f32,
                trace_slot: if self.trace { i as i32 } else { -1 },
                pad1: 0.0,
                pad2: 0.0,
            })
            .collect();
        Ok(Launch {
            vehicle: GpuVehicle::new(&vp, &integ),
            params,
            total_steps: integ.steps(),
            trace_every: integ.trace_every(),
            n_traced: if self.trace { self.maneuvers.len() } else { 0 },
            outcomes: None,
            binding5: None,
        })
    }

    fn status(o: &GpuSteerOutcome) -> (u32, u32) {
        (o.status, o.step)
    }

    fn finish(
        &self,
        launch: &Launch<GpuSteerParams, GpuSteerOutcome>,
        outs: Vec<GpuSteerOutcome>,
        raw: Vec<GpuTraceSample>,
    ) -> SteerResult {
        let steering_ratio = VehicleParams::<f32>::from_file(&self.vehicle).steering_ratio;
        let outcomes = outs
            .iter()
            .zip(&self.maneuvers)
            .map(|(o, m)| {
                let n = o.n_window.max(1) as f64;
                SteerOutcome {
                    yaw_rate_ss_radps: o.sum_yaw_rate as f64 / n,
                    ay_ss_mps2: o.sum_ay as f64 / n,
                    ay_ground_ss_mps2: o.sum_ay_ground as f64 / n,
                    speed_ss_mps: o.sum_speed as f64 / n,
                    wheel_steer_rad: (m.steer_deg.to_radians() as f32 * steering_ratio) as f64,
                    rolled_over: o.status == STATUS_ROLLED_OVER,
                    spun_out: o.spun_out != 0,
                    max_sideslip_deg: (o.max_sideslip as f64).to_degrees(),
                    phi_max_deg: (o.phi_max as f64).to_degrees(),
                    yaw_rate_ripple_radps: None,
                    diverged: o.status == STATUS_DIVERGED,
                }
            })
            .collect();
        let traces = slice_traces(&raw, outs[..launch.n_traced].iter().map(|o| o.step), launch.total_steps, launch.trace_every);
        SteerResult { outcomes, traces }
    }

    fn cpu<T: Real + Send + Sync>(&self) -> SteerResult {
        let vp = VehicleParams::<T>::from_file(&self.vehicle);
        let runs: Vec<_> = self.maneuvers.par_iter().map(|m| run_step_steer(&vp, m, &self.integ, self.trace)).collect();
        let traces = if self.trace { runs.iter().map(|r| r.1.clone()).collect() } else { vec![] };
        SteerResult { outcomes: runs.into_iter().map(|r| r.0).collect(), traces }
    }
}
