//! The GPU path of the batch API (wgpu): adapter choice, pipelines, and the
//! chunked dispatch loop. Instance parameters, state and outcomes live in
//! storage buffers, the vehicle in a uniform buffer; one dispatch advances
//! every running instance up to `steps_this_dispatch` steps with the state in
//! registers, and only outcome summaries (and requested traces) come back.

use super::job::KernelJob;
use super::layout::*;
use super::shaders::{kernel_source, validate, Kernel};
use super::specialization::Specialization;
use super::{Batch, BatchResult, Progress, ProgressFn, SensingBatch, SensingResult};
use crate::physics::params::VehicleParams;
use crate::physics::soil::SoilParams;
use crate::simulation::sensing_run::{Label, Maneuver, SensingOutcome};
use crate::simulation::soil_trip::{EndReason, Outcome, TraceRow};
use bytemuck::Zeroable;
use std::collections::HashMap;
use std::mem::size_of;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use wgpu::util::DeviceExt;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found (wgpu sees none: no Vulkan/Metal/DX12/GL driver). Install Mesa's software Vulkan driver (`bash scripts/setup-system.sh`: mesa-vulkan-drivers, libvulkan1) or use `--backend cpu`")]
    NoAdapter,
    #[error("adapter {adapter}: cannot open a device: {message}")]
    RequestDevice { adapter: String, message: String },
    #[error("adapter {adapter}: {message}")]
    Device { adapter: String, message: String },
    #[error("{0}")]
    Shader(String),
}

/// How an adapter is described in logs and outputs.
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// Vulkan, Metal, DX12 (the GL backend adds nothing for compute and its EGL
/// probe prints noise on headless machines); `WGPU_BACKEND` overrides.
fn instance() -> wgpu::Instance {
    let desc = wgpu::InstanceDescriptor { backends: wgpu::Backends::PRIMARY, ..wgpu::InstanceDescriptor::new_without_display_handle() };
    wgpu::Instance::new(desc.with_env())
}

/// Every adapter wgpu sees.
pub fn list_adapters() -> Vec<wgpu::AdapterInfo> {
    pollster::block_on(instance().enumerate_adapters(wgpu::Backends::all())).iter().map(|a| a.get_info()).collect()
}

fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// Most steps one dispatch runs. Mesa's llvmpipe (the software adapter) stops
/// a shader's loops after 65535 iterations in all, silently: the full model's
/// step runs about 25 loop iterations, so a dispatch of 6000 steps ended at
/// step 3450 (caught by the unfinished-instance check below). 500 steps stay
/// well inside that limit on every adapter.
pub const MAX_STEPS_PER_DISPATCH: u32 = 500;

pub struct GpuEngine {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// Every kernel's module, in the order of shaders::KERNELS.
    modules: Vec<wgpu::ShaderModule>,
    /// Pipelines by kernel and specialization: those of the kernels not
    /// specialized per batch built at start (so that a driver error shows at
    /// once), the soil-trip kernels' per specialization on first use; all kept.
    pipelines: Mutex<HashMap<(Kernel, Specialization), wgpu::ComputePipeline>>,
    workgroup_size: u32,
    lost: Arc<Mutex<Option<String>>>,
    max_binding: u64,
}

fn layout_entry(binding: u32, kind: BindingKind) -> wgpu::BindGroupLayoutEntry {
    let ty = match kind {
        BindingKind::Uniform => wgpu::BufferBindingType::Uniform,
        BindingKind::StorageRead => wgpu::BufferBindingType::Storage { read_only: true },
        BindingKind::StorageReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
    };
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

/// A compute pipeline of `kernel` (entry point `main`) with the override
/// constants of `spec`; a driver error names the kernel.
fn build_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    adapter: &str,
    kernel: Kernel,
    module: &wgpu::ShaderModule,
    spec: &Specialization,
) -> Result<wgpu::ComputePipeline, GpuError> {
    let constants = spec.constants();
    let constants: Vec<(&str, f64)> = constants.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let p = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(kernel.name()),
        layout: Some(layout),
        module,
        entry_point: Some("main"),
        compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
        cache: None,
    });
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(GpuError::Device { adapter: adapter.to_string(), message: format!("{} kernel: {e}", kernel.name()) });
    }
    Ok(p)
}

impl GpuEngine {
    /// Opens the best adapter: a real GPU when there is one, else the software one.
    pub fn new() -> Result<Self, GpuError> {
        let inst = instance();
        let mut adapters = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
        adapters.sort_by_key(|a| (rank(a.get_info().device_type), a.get_info().backend != wgpu::Backend::Vulkan));
        let adapter = adapters.into_iter().next().ok_or(GpuError::NoAdapter)?;
        Self::with_adapter(adapter)
    }

    pub fn with_adapter(adapter: wgpu::Adapter) -> Result<Self, GpuError> {
        let info = adapter.get_info();
        let name = describe(&info);
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("rollmap"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: Default::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: Default::default(),
        }))
        .map_err(|e| GpuError::RequestDevice { adapter: name.clone(), message: e.to_string() })?;
        let lost = Arc::new(Mutex::new(None));
        let lost_cb = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            *lost_cb.lock().unwrap() = Some(format!("device lost ({reason:?}): {message}"));
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("batch"),
            entries: &BINDINGS.iter().enumerate().map(|(i, (_, kind))| layout_entry(i as u32, *kind)).collect::<Vec<_>>(),
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("batch"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let workgroup_size = workgroup_size_for(info.device_type);
        let module = |kernel: Kernel| -> Result<wgpu::ShaderModule, GpuError> {
            validate(kernel).map_err(GpuError::Shader)?;
            let src = with_workgroup_size(&kernel_source(kernel).0, workgroup_size)
                .ok_or_else(|| GpuError::Shader(format!("{} kernel: the prelude declares no WORKGROUP_SIZE", kernel.name())))?;
            let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
            let m = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(kernel.name()),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(GpuError::Device { adapter: name.clone(), message: format!("{} kernel: {e}", kernel.name()) });
            }
            Ok(m)
        };
        let modules = Kernel::ALL.iter().map(|&k| module(k)).collect::<Result<Vec<_>, _>>()?;
        let generic = Specialization::generic();
        let mut pipelines = HashMap::new();
        for (&k, m) in Kernel::ALL.iter().zip(&modules) {
            // The soil-trip kernels run specialized; their generic pipeline only where asked for.
            if !k.spec().specialized {
                pipelines.insert((k, generic), build_pipeline(&device, &pl, &name, k, m, &generic)?);
            }
        }
        let max_binding = limits.max_storage_buffer_binding_size;
        Ok(GpuEngine {
            device,
            queue,
            info,
            layout,
            pipeline_layout: pl,
            modules,
            pipelines: Mutex::new(pipelines),
            workgroup_size,
            lost,
            max_binding,
        })
    }

    /// How many contiguous blocks the adapter splits a dispatch's workgroups
    /// into, one per thread, or 1 where it schedules them dynamically (a
    /// GPU). Mesa's llvmpipe (lavapipe) gives each of its threads
    /// (`LP_NUM_THREADS`, else one per CPU) an equal run of consecutive
    /// workgroups (lp_cs_tpool: iter_per_thread = workgroups / threads), so
    /// a batch ordered longest first would put all the long instances on one thread.
    fn contiguous_blocks(&self) -> usize {
        if self.info.device_type != wgpu::DeviceType::Cpu {
            return 1;
        }
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        std::env::var("LP_NUM_THREADS").ok().and_then(|v| v.trim().parse::<usize>().ok()).filter(|&n| n > 0).unwrap_or(cpus)
    }

    /// The pipeline of `kernel` specialized as `spec` (generic for a kernel
    /// that is not specialized per batch); built on first use and kept.
    fn pipeline(&self, kernel: Kernel, spec: Specialization) -> Result<wgpu::ComputePipeline, GpuError> {
        let spec = if kernel.spec().specialized { spec } else { Specialization::generic() };
        let mut cache = self.pipelines.lock().unwrap();
        if let Some(p) = cache.get(&(kernel, spec)) {
            return Ok(p.clone());
        }
        let module = &self.modules[kernel as usize];
        let p = build_pipeline(&self.device, &self.pipeline_layout, &self.adapter_label(), kernel, module, &spec)?;
        cache.insert((kernel, spec), p.clone());
        Ok(p)
    }

    /// Pretends the adapter's storage-binding limit is `bytes` (at most the
    /// real one): how the tests reach the batch splitting and the size
    /// errors without a batch of a hundred megabytes.
    pub fn limit_binding_size(&mut self, bytes: u64) {
        self.max_binding = self.max_binding.min(bytes);
    }

    pub fn adapter_label(&self) -> String {
        describe(&self.info)
    }

    pub fn info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    fn err(&self, message: impl Into<String>) -> GpuError {
        GpuError::Device { adapter: self.adapter_label(), message: message.into() }
    }

    fn check_lost(&self) -> Result<(), GpuError> {
        if let Some(m) = self.lost.lock().unwrap().clone() {
            return Err(self.err(m));
        }
        Ok(())
    }

    /// Reads a buffer back to the host (blocking).
    fn read_back<T: bytemuck::Pod>(&self, src: &wgpu::Buffer, bytes: u64) -> Result<Vec<T>, GpuError> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(src, 0, &staging, 0, bytes);
        self.queue.submit([enc.finish()]);
        // The mapping's result by channel, not a flag read after our poll:
        // with two threads on one device (held-out folds in parallel) the
        // other thread's poll may be the one that runs this callback, after
        // our poll has returned; a flag then read false, and the fold lost
        // its P(rollover) ("mapping a result buffer failed").
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r.is_ok());
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| self.err(format!("waiting for the GPU: {e}")))?;
        self.check_lost()?;
        if !rx.recv().unwrap_or(false) {
            return Err(self.err("mapping a result buffer failed"));
        }
        let view = staging.get_mapped_range(..).map_err(|e| self.err(format!("reading a result buffer: {e:?}")))?;
        let out = bytemuck::cast_slice::<u8, T>(&view).to_vec();
        drop(view);
        staging.unmap();
        Ok(out)
    }

    /// Runs a batch of soil trips to completion, on the kernel specialized for it.
    pub fn soil_trips(&self, batch: &Batch, progress: Option<ProgressFn>) -> Result<BatchResult, GpuError> {
        let vp = VehicleParams::<f32>::from_file(&batch.vehicle);
        self.run_soil_trips(batch, &vp, Specialization::of_batch(batch, &vp), progress)
    }

    /// Runs a batch of soil trips on the kernel specialized as `spec`, which
    /// must be right for the batch (`Specialization::generic()` always is).
    pub fn soil_trips_as(&self, batch: &Batch, spec: Specialization, progress: Option<ProgressFn>) -> Result<BatchResult, GpuError> {
        self.run_soil_trips(batch, &VehicleParams::from_file(&batch.vehicle), spec, progress)
    }

    /// The pipeline is built, if new, before the clock starts.
    fn run_soil_trips(
        &self,
        batch: &Batch,
        vp: &VehicleParams<f32>,
        spec: Specialization,
        progress: Option<ProgressFn>,
    ) -> Result<BatchResult, GpuError> {
        // A batch larger than the binding limit allows runs as consecutive
        // parts (instances are independent, so each outcome is the one the
        // whole batch would give); with traces it is refused by run_kernel's
        // check, which names the buffer and the largest batch that fits.
        let per_instance =
            [size_of::<GpuInstanceParams>(), size_of::<GpuInstanceState>(), size_of::<GpuInstanceOutcome>()].into_iter().max().unwrap();
        let fits = ((self.max_binding / per_instance as u64) as usize).max(1);
        if batch.trace.is_empty() && batch.instances.len() > fits {
            let start = Instant::now();
            let total = batch.instances.len();
            let mut whole = BatchResult { outcomes: vec![], traces: vec![], instance_steps: 0, elapsed_s: 0.0, backend: String::new() };
            for part in batch.instances.chunks(fits) {
                let sub = Batch { instances: part.to_vec(), ..batch.clone() };
                let (done, steps) = (whole.outcomes.len(), whole.instance_steps);
                let feed = |q: Progress| {
                    if let Some(p) = progress {
                        p(Progress {
                            finished: done + q.finished,
                            total,
                            instance_steps: steps + q.instance_steps,
                            elapsed_s: start.elapsed().as_secs_f64(),
                        })
                    }
                };
                let r = self.run_soil_trips(&sub, vp, spec, Some(&feed))?;
                whole.outcomes.extend(r.outcomes);
                whole.instance_steps += r.instance_steps;
                whole.backend = r.backend;
            }
            whole.elapsed_s = start.elapsed().as_secs_f64();
            return Ok(whole);
        }
        // The pipeline is built, if new, before the clock starts.
        self.pipeline(batch.model.into(), spec)?;
        let start = Instant::now();
        let vehicle = GpuVehicle::new(vp, &batch.integ);
        let params: Vec<GpuInstanceParams> = batch
            .instances
            .iter()
            .enumerate()
            .map(|(i, inst)| GpuInstanceParams::of(inst, batch.trace.iter().position(|&t| t == i).map(|s| s as i32).unwrap_or(-1)))
            .collect();
        let total_steps = batch.total_steps();
        let trace_every = batch.trace_every();
        let (outcomes, traces_raw): (Vec<GpuInstanceOutcome>, _) = self.run_kernel(
            batch.model.into(),
            spec,
            &vehicle,
            &params,
            total_steps,
            trace_every,
            batch.trace.len(),
            progress,
            |o: &GpuInstanceOutcome| (o.status, o.step),
            KernelInit::default(),
        )?;
        let h = batch.integ.dt_s;
        let traces = slice_traces(&traces_raw, batch.trace.iter().map(|&i| outcomes[i].step), total_steps, trace_every);
        Ok(BatchResult {
            instance_steps: outcomes.iter().map(|o| o.step as u64).sum(),
            outcomes: outcomes.iter().map(|o| to_outcome(o, h)).collect(),
            traces,
            elapsed_s: start.elapsed().as_secs_f64(),
            backend: format!("gpu: {}", self.adapter_label()),
        })
    }

    /// Runs a kernel job (engine/job.rs) through the shared dispatch loop.
    pub fn run_job<J: KernelJob>(&self, job: &J) -> Result<J::Output, GpuError> {
        let l = job.launch().map_err(|e| self.err(format!("{} kernel: {e}", J::KERNEL.name())))?;
        let init = KernelInit { outcomes: l.outcomes.as_deref(), binding5: l.binding5.as_deref() };
        let (outs, raw) = self.run_kernel(
            J::KERNEL,
            Specialization::generic(),
            &l.vehicle,
            &l.params,
            l.total_steps,
            l.trace_every,
            l.n_traced,
            None,
            J::status,
            init,
        )?;
        Ok(job.finish(&l, outs, raw))
    }

    /// Sensing runs (kernel `sensing`): the detector settings go to binding 5;
    /// per instance only the label, the deadline and the fire times come back.
    pub fn sensing_runs(&self, batch: &SensingBatch, progress: Option<ProgressFn>) -> Result<SensingResult, GpuError> {
        let start = Instant::now();
        let vp = VehicleParams::<f32>::from_file(&batch.vehicle);
        let total_steps = batch.total_steps();
        let vehicle = GpuVehicle::new(&vp, &batch.integ);
        let u = &batch.unit;
        let dt = batch.integ.dt_s * u.sample_every as f64;
        let params: Vec<GpuSensingParams> = batch
            .instances
            .iter()
            .map(|inst| {
                // steer: input, start, step ramp, sine frequency, sine dwell.
                let (soil, speed, yaw, steer) = match inst.maneuver {
                    Maneuver::SoilTrip { soil, speed_mps, yaw_rad } => (soil, speed_mps, yaw_rad, [0.0; 5]),
                    Maneuver::StepSteer { speed_mps, steer_rad, start_s, ramp_s, .. } => {
                        (SoilParams::rigid_road(), speed_mps, 0.0, [steer_rad, start_s, ramp_s, 0.0, 0.0])
                    }
                    Maneuver::SineWithDwell { speed_mps, steer_rad, start_s, freq_hz, dwell_s, .. } => {
                        (SoilParams::rigid_road(), speed_mps, 0.0, [steer_rad, start_s, 0.0, freq_hz, dwell_s])
                    }
                    Maneuver::Fishhook { speed_mps, steer_rad, start_s, ramp_s, dwell_s, .. } => {
                        (SoilParams::rigid_road(), speed_mps, 0.0, [steer_rad, start_s, ramp_s, 0.0, dwell_s])
                    }
                };
                GpuSensingParams {
                    instance: GpuInstanceParams::of(&crate::engine::Instance { soil, speed_mps: speed, yaw_rad: yaw }, -1),
                    maneuver: inst.maneuver.code(),
                    steer_input: steer[0] as f32,
                    steer_start: steer[1] as f32,
                    steer_ramp: steer[2] as f32,
                    sine_frequency: steer[3] as f32,
                    steer_dwell: steer[4] as f32,
                    end_step: inst.maneuver.end_step(&batch.integ),
                    seed: inst.seed,
                    sample_every: u.sample_every,
                    n_settings: batch.settings.len() as u32,
                    gyro_bias: inst.gyro_bias_radps as f32,
                    bias_hat: inst.bias_hat_radps as f32,
                    gyro_sigma: u.gyro_noise_radps as f32,
                    gyro_range: u.gyro_range_radps as f32,
                    alpha: (dt / (u.rate_filter_tau_s + dt)) as f32,
                    deadline: u.deadline_roll_deg.to_radians() as f32,
                    v_y_hat: inst.v_y_hat_mps as f32,
                    acc_sigma: u.acc_noise_mps2 as f32,
                    acc_bias_y: inst.acc_bias_mps2[0] as f32,
                    acc_bias_z: inst.acc_bias_mps2[1] as f32,
                    observer_window: u.observer_window,
                    observer_tilt: u.observer_tilt,
                    pad1: 0,
                    pad2: 0,
                    v_crit_lat: {
                        let mut v = [[0.0f32; 4]; 2];
                        for (k, x) in inst.v_crit_lat_mps.iter().enumerate() {
                            v[k / 4][k % 4] = *x as f32;
                        }
                        v
                    },
                }
            })
            .collect();
        let mut settings: Vec<GpuDetectorSetting> = batch.settings.iter().map(GpuDetectorSetting::of).collect();
        if settings.is_empty() {
            settings.push(GpuDetectorSetting::zeroed());
        }
        let (outs, _): (Vec<GpuSensingOutcome>, _) = self.run_kernel(
            Kernel::Sensing,
            Specialization::generic(),
            &vehicle,
            &params,
            total_steps,
            total_steps.max(1),
            0,
            progress,
            |o: &GpuSensingOutcome| (o.run.status, o.run.step),
            KernelInit { outcomes: None, binding5: Some(bytemuck::cast_slice(&settings)) },
        )?;
        let h = batch.integ.dt_s;
        let n_settings = batch.settings.len();
        let outcomes = outs
            .iter()
            .map(|o| {
                let label = Label::of(end_reason(o.run.status));
                SensingOutcome {
                    label,
                    t_end_s: o.run.step as f64 * h,
                    t_rollover_s: (label == Label::Rollover).then_some(o.run.t_rollover as f64),
                    t_deadline_s: (o.t_deadline >= 0.0).then_some(o.t_deadline as f64),
                    phi_max_deg: (o.run.phi_max as f64).to_degrees(),
                    fire_s: (0..n_settings)
                        .map(|j| {
                            let f = o.fire[j / 4][j % 4];
                            (f >= 0.0).then_some(f as f64)
                        })
                        .collect(),
                    features: (o.observed > 0.5)
                        .then(|| crate::physics::detectors::observer_features(o.sink as f64, o.shear as f64, o.tilt as f64)),
                }
            })
            .collect();
        Ok(SensingResult {
            instance_steps: outs.iter().map(|o| o.run.step as u64).sum(),
            outcomes,
            elapsed_s: start.elapsed().as_secs_f64(),
            backend: format!("gpu: {}", self.adapter_label()),
        })
    }

    /// The chunked dispatch loop shared by every kernel: uploads the vehicle and
    /// the per-instance parameters, dispatches until every instance finished
    /// or the steps ran out, and reads back the outcomes and traces.
    ///
    /// The batch goes to the adapter with its workgroups dealt into one block
    /// per thread of an adapter that splits a dispatch into such blocks
    /// (dealt_order), and the outcomes come back in the batch's order. Traces
    /// go by trace slot, which the parameters carry, so they need no reordering.
    #[allow(clippy::too_many_arguments)]
    fn run_kernel<P: bytemuck::Pod, O: bytemuck::Pod>(
        &self,
        kernel: Kernel,
        spec: Specialization,
        vehicle: &GpuVehicle,
        params: &[P],
        total_steps: u32,
        trace_every: u32,
        n_traced: usize,
        progress: Option<ProgressFn>,
        status: fn(&O) -> (u32, u32),
        first: KernelInit<'_, O>,
    ) -> Result<(Vec<O>, Vec<GpuTraceSample>), GpuError> {
        let order = dealt_order(params.len(), self.workgroup_size as usize, self.contiguous_blocks());
        let params: &[P] = &order.iter().map(|&i| params[i]).collect::<Vec<P>>();
        let init: Option<Vec<O>> = first.outcomes.map(|o| order.iter().map(|&i| o[i]).collect());
        let first = KernelInit { outcomes: init.as_deref(), binding5: first.binding5 };
        let n = params.len();
        let pipeline = &self.pipeline(kernel, spec)?;
        let start = Instant::now();
        if n == 0 {
            return Ok((vec![], vec![]));
        }
        let state_bytes = (n * std::mem::size_of::<GpuInstanceState>()) as u64;
        let per_slot = (total_steps / trace_every) as usize;
        let trace_len = (n_traced * per_slot).max(1);
        let trace_bytes = (trace_len * std::mem::size_of::<GpuTraceSample>()) as u64;
        // Every storage buffer against the binding limit before anything is
        // created (wgpu would fail later with a message that names no batch).
        // Binding 5, shared by the batch: its input, or the traces (sized by the traced instances, not by the batch).
        let samples_label = format!("samples (binding 5: {})", kernel.spec().samples_label);
        let binding5 = (samples_label.as_str(), first.binding5.map_or(trace_bytes, |b| b.len() as u64), 0);
        check_buffer_sizes(
            self.max_binding,
            n,
            &[
                ("params", std::mem::size_of_val(params) as u64, std::mem::size_of::<P>() as u64),
                ("states", state_bytes, std::mem::size_of::<GpuInstanceState>() as u64),
                ("outcomes", (n * std::mem::size_of::<O>()) as u64, std::mem::size_of::<O>() as u64),
                binding5,
            ],
        )
        .map_err(|m| self.err(m))?;
        let d = &self.device;
        let scope = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let init =
            |label, contents: &[u8], usage| d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage });
        let vehicle_buf = init("vehicle", bytemuck::bytes_of(vehicle), wgpu::BufferUsages::UNIFORM);
        let control_buf = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("control"),
            size: std::mem::size_of::<GpuControl>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let params_buf = init("params", bytemuck::cast_slice(params), wgpu::BufferUsages::STORAGE);
        let zero_buf = |label, bytes: u64| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        let states_buf = zero_buf("states", state_bytes);
        let outcome_bytes = (n * std::mem::size_of::<O>()) as u64;
        let rw = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let outcomes_buf = match first.outcomes {
            Some(o) => init("outcomes", bytemuck::cast_slice(o), rw),
            None => zero_buf("outcomes", outcome_bytes),
        };
        let trace_buf = match first.binding5 {
            Some(b) => init(kernel.spec().samples_label, b, rw),
            None => zero_buf(kernel.spec().samples_label, trace_bytes),
        };
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("batch"),
            layout: &self.layout,
            // In the order of BINDINGS.
            entries: &[&vehicle_buf, &control_buf, &params_buf, &states_buf, &outcomes_buf, &trace_buf]
                .iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
                .collect::<Vec<_>>(),
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(self.err(format!("creating buffers: {e}")));
        }
        // Chunks of about 1e7 instance-steps, short enough for a desktop GPU's
        // watchdog, and of at most MAX_STEPS_PER_DISPATCH steps.
        let chunk = ((1.0e7 / n as f64) as u32).clamp(50, MAX_STEPS_PER_DISPATCH).min(total_steps.max(1));
        let groups = (n as u32).div_ceil(self.workgroup_size);
        let mut done_steps = 0u32;
        let mut outcomes: Vec<O>;
        loop {
            let steps = chunk.min(total_steps - done_steps);
            let control = GpuControl {
                n_instances: n as u32,
                steps_this_dispatch: steps,
                total_steps,
                trace_every,
                exact_zero: 0,
                ..Zeroable::zeroed()
            };
            self.queue.write_buffer(&control_buf, 0, bytemuck::bytes_of(&control));
            let scope = d.push_error_scope(wgpu::ErrorFilter::Validation);
            let mut enc = d.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("step"), timestamp_writes: None });
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            self.queue.submit([enc.finish()]);
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(self.err(format!("dispatch: {e}")));
            }
            done_steps += steps;
            outcomes = self.read_back(&outcomes_buf, outcome_bytes)?;
            let finished = outcomes.iter().filter(|o| status(o).0 >= STATUS_ROLLED_OVER).count();
            if let Some(p) = progress {
                let steps_sum = outcomes.iter().map(|o| status(o).1 as u64).sum();
                p(Progress { finished, total: n, instance_steps: steps_sum, elapsed_s: start.elapsed().as_secs_f64() });
            }
            if finished == n || done_steps >= total_steps {
                break;
            }
        }
        if let Some(bad) = outcomes.iter().position(|o| status(o).0 < STATUS_ROLLED_OVER) {
            let (st, step) = status(&outcomes[bad]);
            return Err(self.err(format!(
                "instance {} did not finish (status {st} after {step} of {total_steps} steps): kernel and host disagree on the step count",
                order[bad]
            )));
        }
        let traces_raw: Vec<GpuTraceSample> = if n_traced == 0 { vec![] } else { self.read_back(&trace_buf, trace_bytes)? };
        let mut back: Vec<Option<O>> = vec![None; n];
        for (&i, o) in order.iter().zip(outcomes) {
            back[i] = Some(o);
        }
        Ok((back.into_iter().map(|o| o.expect("every instance once")).collect(), traces_raw))
    }
}

/// The order in which a batch of `n` instances goes to the kernel (new
/// position -> index in the batch): its whole workgroups of `wg`, in turn,
/// dealt round-robin into `blocks` contiguous blocks, the last partial
/// workgroup at the end. A workgroup keeps its members (neighbours in a
/// batch are alike, e.g. one candidate's runs sorted by length, or one soil
/// at neighbouring speeds, and a workgroup costs as much as its longest
/// member), while every block gets the same mix of the batch's workgroups:
/// llvmpipe gives each thread one equal run of consecutive workgroups, so
/// a batch whose long instances sit together (a calibration's runs sorted
/// longest first; the road maneuvers after the soil trips of a sensing
/// study) had put them on one thread. The identity for one block.
pub fn dealt_order(n: usize, wg: usize, blocks: usize) -> Vec<usize> {
    let wg = wg.max(1);
    let full = n / wg;
    let blocks = blocks.clamp(1, full.max(1));
    let mut order = Vec::with_capacity(n);
    for b in 0..blocks {
        for g in (b..full).step_by(blocks) {
            order.extend(g * wg..(g + 1) * wg);
        }
    }
    order.extend(full * wg..n);
    order
}

/// Checks each storage buffer of a batch of `n` instances, as (label, bytes,
/// bytes per instance; 0: shared by all), against the adapter's binding
/// limit; the error names the buffer, the batch size and the largest batch
/// that fits.
pub fn check_buffer_sizes(limit: u64, n: usize, buffers: &[(&str, u64, u64)]) -> Result<(), String> {
    // The buffer that allows the smallest batch is the one to name.
    let mut worst: Option<(&str, u64, u64)> = None;
    for &(label, bytes, per_instance) in buffers {
        if bytes <= limit {
            continue;
        }
        if per_instance == 0 {
            return Err(format!(
                "{label} buffer: {bytes} bytes (whatever the batch size) exceed the adapter's binding limit of {limit} bytes"
            ));
        }
        let fixed = bytes.saturating_sub(per_instance * n as u64);
        let fits = limit.saturating_sub(fixed) / per_instance;
        if worst.is_none_or(|w| fits < w.2) {
            worst = Some((label, bytes, fits));
        }
    }
    match worst {
        None => Ok(()),
        Some((label, bytes, fits)) => Err(format!(
            "{label} buffer: a batch of {n} instances needs {bytes} bytes, above the adapter's binding limit of {limit} bytes; \
             the largest batch that fits is {fits} instances: split the batch"
        )),
    }
}

/// Initial contents of a kernel's outcome buffer and of binding 5 (zeros and
/// the trace buffer when absent).
pub struct KernelInit<'a, O> {
    pub outcomes: Option<&'a [O]>,
    pub binding5: Option<&'a [u8]>,
}

impl<O> Default for KernelInit<'_, O> {
    fn default() -> Self {
        KernelInit { outcomes: None, binding5: None }
    }
}

/// Cuts the trace buffer into one trace per slot, each as long as its
/// instance ran (`steps` per slot, in slot order).
pub fn slice_traces(raw: &[GpuTraceSample], steps: impl Iterator<Item = u32>, total_steps: u32, trace_every: u32) -> Vec<Vec<TraceRow>> {
    let per_slot = (total_steps / trace_every) as usize;
    steps
        .enumerate()
        .map(|(slot, step)| {
            let n_samples = (step as usize / trace_every as usize).min(per_slot);
            raw[slot * per_slot..slot * per_slot + n_samples].iter().map(trace_row).collect()
        })
        .collect()
}

fn trace_row(s: &GpuTraceSample) -> TraceRow {
    TraceRow {
        t_s: s.t as f64,
        roll_deg: (s.roll as f64).to_degrees(),
        gyro_x_radps: s.gyro_x as f64,
        gyro_y_radps: s.gyro_y as f64,
        gyro_z_radps: s.gyro_z as f64,
        acc_x_mps2: s.acc_x as f64,
        acc_y_mps2: s.acc_y as f64,
        acc_z_mps2: s.acc_z as f64,
        speed_mps: s.speed as f64,
        lateral_m: s.lateral as f64,
    }
}

/// Why a kernel's run ended, from its status code (the one mapping; a run
/// still new or running at the end counts as diverged, which run_kernel's
/// unfinished-instance check rules out before).
pub fn end_reason(status: u32) -> EndReason {
    match status {
        STATUS_ROLLED_OVER => EndReason::RolledOver,
        STATUS_AT_REST => EndReason::AtRest,
        STATUS_SETTLED => EndReason::Settled,
        STATUS_END_TIME => EndReason::Undecided,
        _ => EndReason::Diverged,
    }
}

/// Converts a kernel outcome into the scenario's [`Outcome`].
pub fn to_outcome(o: &GpuInstanceOutcome, h: f64) -> Outcome {
    let end = end_reason(o.status);
    Outcome {
        rolled_over: end == EndReason::RolledOver,
        phi_max_deg: (o.phi_max as f64).to_degrees(),
        t_phi_max_s: o.t_phi_max as f64,
        t_rollover_s: (end == EndReason::RolledOver).then_some(o.t_rollover as f64),
        peak_roll_rate_radps: o.peak_roll_rate as f64,
        lateral_slide_m: o.lateral as f64,
        final_speed_mps: o.final_speed as f64,
        t_end_s: o.step as f64 * h,
        end,
        diverged: end == EndReason::Diverged,
    }
}

#[cfg(test)]
mod tests {
    use super::{check_buffer_sizes, dealt_order};

    #[test]
    fn a_batchs_workgroups_are_dealt_into_blocks_whole_and_every_instance_once() {
        // 5 whole workgroups of 2 and a partial one, dealt into 2 blocks:
        // groups 0, 2, 4 | 1, 3, then the partial group.
        assert_eq!(dealt_order(11, 2, 2), vec![0, 1, 4, 5, 8, 9, 2, 3, 6, 7, 10]);
        for (n, wg, blocks) in [(0, 8, 2), (7, 8, 2), (96, 8, 2), (3600, 8, 3), (100, 64, 1), (1000, 8, 16)] {
            let o = dealt_order(n, wg, blocks);
            let mut seen = o.clone();
            seen.sort();
            assert_eq!(seen, (0..n).collect::<Vec<_>>(), "n {n}, wg {wg}, blocks {blocks}");
            // Whole workgroups stay whole.
            for c in o.chunks(wg).filter(|c| c.len() == wg) {
                assert!(c.windows(2).all(|w| w[1] == w[0] + 1) && c[0] % wg == 0, "{c:?}");
            }
        }
        assert_eq!(dealt_order(100, 64, 1), (0..100).collect::<Vec<_>>());
    }

    #[test]
    fn a_buffer_above_the_binding_limit_names_itself_and_the_largest_batch() {
        // 320 B of outcome per instance under a 1 MiB limit.
        let limit = 1 << 20;
        assert!(check_buffer_sizes(limit, 3000, &[("states", 3000 * 176, 176), ("outcomes", 3000 * 320, 320)]).is_ok());
        let e = check_buffer_sizes(limit, 4000, &[("states", 4000 * 176, 176), ("outcomes", 4000 * 320, 320)]).unwrap_err();
        assert!(e.starts_with("outcomes buffer: a batch of 4000 instances"), "{e}");
        assert!(e.contains("the largest batch that fits is 3276 instances"), "{e}");
        let e = check_buffer_sizes(limit, 10, &[("samples", limit + 1, 0)]).unwrap_err();
        assert!(e.contains("samples buffer") && e.contains("whatever the batch size"), "{e}");
    }
}
