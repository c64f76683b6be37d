//! The `rollmap` subcommands.

mod gpu;
mod measured;
mod run;
mod sensing;
mod study;
mod tire;

use clap::{Parser, Subcommand};

/// rollmap: vehicle soil-trip rollover simulations (flying-floor sled test into
/// a sand bed) with a TMeasy tire and soft-soil model, in two fidelities.
///
/// Units are SI unless an option says otherwise (km/h and degrees are named as such).
#[derive(Parser)]
#[command(name = "rollmap", version, about, long_about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Run one soil trip (or, with --maneuver step-steer, one step steer) and print its outcome; --out writes trace CSV and plot.
    Run(run::RunArgs),
    /// Steady-state cornering over speed and steering input (step steers, the paper's Figure 6).
    SteadyState(run::SteadyArgs),
    /// Find the critical sled speed of one cell by bisection.
    Critical(run::CriticalArgs),
    /// Tire characteristics of a vehicle's tire data: F_x(s_x), F_y(s_y), combined slip.
    Tire(tire::TireArgs),
    /// List the GPU adapters wgpu sees and the one rollmap would use.
    Adapters(gpu::AdaptersArgs),
    /// Cross-check the GPU kernels against the CPU reference (f32 and f64) on random instances.
    Crosscheck(gpu::CrosscheckArgs),
    /// Benchmark instance-steps per second of each model on the GPU and CPU paths.
    Bench(gpu::BenchArgs),
    /// Run a parameter study: rollover-threshold maps (map.csv, heatmaps, summary.md).
    Study(study::StudyArgs),
    /// Merge the shard folders of one study into one map.
    Merge(study::MergeArgs),
    /// Write a series in the measured-data format from the full model, with sensor noise and biases.
    SynthSeries(measured::SynthArgs),
    /// Read a measured series and report its runs and defects (file and row).
    Series(measured::SeriesArgs),
    /// Calibrate the soil model to a measured series, trace the residual to an effect, report before/after.
    Calibrate(measured::CalibrateArgs),
    /// Predict rollover from a calibration: the outcome at the estimate and P(rollover) over the posterior, per speed and yaw.
    Predict(measured::PredictArgs),
    /// Rollover sensing: detectors over an ensemble of soil trips and misuse maneuvers (events, ROC, tuned settings), or a tuned detector on a measured series.
    Sensing(sensing::SensingArgs),
    /// Write (and with --submit, submit) a Slurm job array that runs a study in shards plus a merge job.
    Slurm(study::SlurmArgs),
}

pub fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(a) => run::run_command(a),
        Command::Critical(a) => run::critical(a),
        Command::SteadyState(a) => run::steady_state(a),
        Command::Tire(a) => tire::tire(a),
        Command::Adapters(a) => gpu::adapters(a),
        Command::Crosscheck(a) => gpu::crosscheck(a),
        Command::Bench(a) => gpu::bench(a),
        Command::Study(a) => study::study(a),
        Command::Merge(a) => study::merge(a),
        Command::Slurm(a) => study::slurm(a),
        Command::SynthSeries(a) => measured::synth(a),
        Command::Series(a) => measured::series(a),
        Command::Calibrate(a) => measured::calibrate(a),
        Command::Predict(a) => measured::predict(a),
        Command::Sensing(a) => sensing::sensing(a),
    }
}
