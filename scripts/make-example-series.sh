#!/usr/bin/env bash
# Remakes the shipped SYNTHETIC example series in studies/measured/ (each
# series.toml records the command that made it). Sensor noise and biases as
# in real sensors: the synth-series defaults (gyro 0.02 rad/s, acc 0.15 m/s^2,
# video roll 0.5 deg; biases up to 0.01 rad/s and 0.1 m/s^2).
set -euo pipefail
cd "$(dirname "$0")/.."
R="cargo run --release --quiet --"
M=studies/measured
$R synth-series --out $M/synthetic-baseline --name synthetic-baseline
$R synth-series --out $M/synthetic-velocity-shear --name synthetic-velocity-shear --effect velocity_shear:k_v_spm=0.3 --seed 2
$R synth-series --out $M/synthetic-log-shear --name synthetic-log-shear --effect velocity_shear_log:k_log=2,v0_mps=0.5 --seed 3
$R synth-series --out $M/synthetic-bulldozing --name synthetic-bulldozing --effect bulldozing:k_b_npm2=150000 --yaw-deg 0,30 --seed 4
$R synth-series --out $M/synthetic-nonlinear-soil --name synthetic-nonlinear-soil --effect nonlinear_soil:soil_n=4.5 --yaw-deg 0,30 --seed 5
$R synth-series --out $M/synthetic-plasticity --name synthetic-plasticity --effect soil_plasticity:elastic_share=0.15 --yaw-deg 0,30 --seed 6
$R synth-series --out $M/synthetic-tire-relaxation --name synthetic-tire-relaxation --effect tire_relaxation:c_patch_npm=3000,d_patch_nspm=20 --seed 7
