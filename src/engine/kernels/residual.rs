//! The calibration residual kernel (shaders/residual.wgsl): every job is one
//! candidate soil on one measured run, simulated by the full model up to its
//! first `samples` samples; what comes back are the residual sums (measured -
//! simulated) per channel, never traces. The CPU mirror takes a sample once
//! the time is within half a step of it, as the kernel does; samples at first
//! contact see the initial state.

use crate::engine::job::{KernelJob, Launch};
use crate::engine::kernels::Kernel;
use crate::engine::layout::{gpu_twin, GpuInstanceParams, GpuTraceSample, GpuVehicle, STATUS_DIVERGED};
use crate::engine::Instance;
use crate::io::VehicleFile;
use crate::physics::driver::Driver;
use crate::physics::full::{full_initial_state, full_observe, full_rates, full_step};
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::physics::soil::SoilParams;
use crate::physics::Observation;
use crate::simulation::soil_trip::Integration;
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

/// Calibration residual jobs: candidate soils on measured runs. `vehicle`
/// carries the series' sensor position; `measured` holds each run's samples
/// as the residual kernel reads them.
#[derive(Clone, Debug)]
pub struct ResidualBatch {
    pub vehicle: VehicleFile,
    pub integ: Integration,
    pub measured: Vec<Vec<GpuMeasuredSample>>,
    pub jobs: Vec<ResidualJob>,
}

/// One job of the residual kernel: a candidate (its soil, speed and yaw) on
/// the first `samples` samples of measured run `run`.
#[derive(Clone, Copy, Debug)]
pub struct ResidualJob {
    pub instance: Instance,
    pub run: usize,
    pub samples: usize,
}

/// Residual sums (measured - simulated) of one job, per channel (gyro xyz, acc xyz).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ResidualSums {
    pub sum: [f64; 6],
    pub sq: [f64; 6],
    pub n: [f64; 6],
    /// Sum of squared video-roll residuals [deg^2] and their count.
    pub roll_sq: f64,
    pub roll_n: f64,
    pub diverged: bool,
}

gpu_twin! {
    /// Twin of WGSL `MeasuredSample`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuMeasuredSample as "MeasuredSample" {
        pub t: f32,
        pub roll_deg: f32,
        pub mask: u32,
        pub pad: u32,
        pub gyro: [f32; 4],
        pub acc: [f32; 4],
    }
}

gpu_twin! {
    /// Twin of WGSL `ResidualOutcome`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuResidualOutcome as "ResidualOutcome" {
        pub status: u32,
        pub step: u32,
        pub first: u32,
        pub count: u32,
        pub next: u32,
        pub pad0: u32,
        pub pad1: u32,
        pub pad2: u32,
        pub sum_gyro: [f32; 4],
        pub sum_acc: [f32; 4],
        pub sq_gyro: [f32; 4],
        pub sq_acc: [f32; 4],
        pub n_gyro: [f32; 4],
        pub n_acc: [f32; 4],
        pub roll: [f32; 4],
    }
}

impl ResidualBatch {
    /// Time of the last sample any job compares [s].
    pub fn t_last(&self) -> f64 {
        self.jobs.iter().filter_map(|j| self.measured[j.run][..j.samples].last()).map(|s| s.t as f64).fold(0.0, f64::max)
    }
}

impl KernelJob for ResidualBatch {
    type Params = GpuInstanceParams;
    type Outcome = GpuResidualOutcome;
    type Output = Vec<ResidualSums>;
    const KERNEL: Kernel = Kernel::Residual;

    fn check(&self) -> anyhow::Result<()> {
        for (i, j) in self.jobs.iter().enumerate() {
            let samples = self.measured.get(j.run).ok_or_else(|| anyhow::anyhow!("residual job {i}: no measured run {}", j.run))?;
            anyhow::ensure!(j.samples <= samples.len(), "residual job {i}: {} samples asked of a run with {}", j.samples, samples.len());
        }
        Ok(())
    }

    fn launch(&self) -> Result<Launch<GpuInstanceParams, GpuResidualOutcome>, String> {
        let vp = VehicleParams::<f32>::from_file(&self.vehicle);
        let h = self.integ.dt_s;
        // Every run's samples one after the other, as binding 5's bytes.
        let (mut offsets, mut first) = (vec![], 0u32);
        let mut samples: Vec<u8> = vec![];
        for m in &self.measured {
            offsets.push(first);
            first += m.len() as u32;
            samples.extend_from_slice(bytemuck::cast_slice(m));
        }
        if samples.is_empty() {
            samples.extend_from_slice(bytemuck::bytes_of(&GpuMeasuredSample::zeroed()));
        }
        let params = self.jobs.iter().map(|j| GpuInstanceParams::of(&j.instance, -1)).collect();
        let init = self
            .jobs
            .iter()
            .map(|j| GpuResidualOutcome { first: offsets[j.run], count: j.samples as u32, ..GpuResidualOutcome::zeroed() })
            .collect();
        let integ = Integration { t_end_s: self.t_last() + 2.0 * h, ..self.integ };
        let total_steps = (integ.t_end_s / h).ceil() as u32 + 1;
        Ok(Launch {
            vehicle: GpuVehicle::new(&vp, &integ),
            params,
            total_steps,
            trace_every: total_steps,
            n_traced: 0,
            outcomes: Some(init),
            binding5: Some(samples),
        })
    }

    fn status(o: &GpuResidualOutcome) -> (u32, u32) {
        (o.status, o.step)
    }

    fn finish(
        &self,
        _: &Launch<GpuInstanceParams, GpuResidualOutcome>,
        outs: Vec<GpuResidualOutcome>,
        _: Vec<GpuTraceSample>,
    ) -> Vec<ResidualSums> {
        let v6 = |a: [f32; 4], b: [f32; 4]| [a[0], a[1], a[2], b[0], b[1], b[2]].map(|x| x as f64);
        outs.iter()
            .map(|o| ResidualSums {
                sum: v6(o.sum_gyro, o.sum_acc),
                sq: v6(o.sq_gyro, o.sq_acc),
                n: v6(o.n_gyro, o.n_acc),
                roll_sq: o.roll[0] as f64,
                roll_n: o.roll[1] as f64,
                diverged: o.status == STATUS_DIVERGED,
            })
            .collect()
    }

    fn cpu<T: Real + Send + Sync>(&self) -> Vec<ResidualSums> {
        let vp = VehicleParams::<T>::from_file(&self.vehicle);
        let h = self.integ.dt_s;
        let hh = T::c(h);
        self.jobs
            .par_iter()
            .map(|j| {
                let soil: SoilParams<T> = j.instance.soil.cast();
                let samples = &self.measured[j.run][..j.samples];
                let mut st = full_initial_state(&vp, T::c(j.instance.speed_mps), T::c(j.instance.yaw_rad));
                let mut out = ResidualSums::default();
                let mut next = 0;
                let accumulate = |out: &mut ResidualSums, next: &mut usize, o: &Observation<T>, t: f64| {
                    while *next < samples.len() && t + 0.5 * h >= samples[*next].t as f64 {
                        accumulate_residual(out, &samples[*next], o);
                        *next += 1;
                    }
                };
                let first = full_observe(&vp, &st, &full_rates(&vp, &soil, &st, &Driver::none(), hh));
                accumulate(&mut out, &mut next, &first, 0.0);
                let mut step = 0u64;
                while next < samples.len() {
                    let r = full_step(&vp, &soil, &mut st, &Driver::none(), hh);
                    step += 1;
                    let o = full_observe(&vp, &st, &r);
                    if o.diverged {
                        out.diverged = true;
                        break;
                    }
                    accumulate(&mut out, &mut next, &o, step as f64 * h);
                }
                out
            })
            .collect()
    }
}

/// Adds the residuals measured - simulated of one sample to the sums
/// (shaders/residual.wgsl `accumulate_residual`, per sample).
fn accumulate_residual<T: Real>(out: &mut ResidualSums, m: &GpuMeasuredSample, o: &Observation<T>) {
    let sim = [o.gyro.x, o.gyro.y, o.gyro.z, o.acc.x, o.acc.y, o.acc.z].map(|x| x.f64());
    let meas = [m.gyro[0], m.gyro[1], m.gyro[2], m.acc[0], m.acc[1], m.acc[2]];
    for c in 0..6 {
        if m.mask & (1 << c) != 0 {
            let r = meas[c] as f64 - sim[c];
            out.sum[c] += r;
            out.sq[c] += r * r;
            out.n[c] += 1.0;
        }
    }
    if m.mask & (1 << 6) != 0 {
        let r = m.roll_deg as f64 - o.phi.f64().to_degrees();
        out.roll_sq += r * r;
        out.roll_n += 1.0;
    }
}
