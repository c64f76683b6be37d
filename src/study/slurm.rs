//! Slurm job arrays for a study: one shard per array task
//! (`SLURM_ARRAY_TASK_ID` = i of `--shard i/N`) and a merge job that depends
//! on the whole array (`--dependency=afterok`). Each shard keeps its own
//! checkpoint, so a rerun of the array (or of one failed task) resumes and
//! finished shards only rewrite their outputs.

use anyhow::{Context, Result};
use std::fmt::Write;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug)]
pub struct SlurmOptions {
    pub study_file: PathBuf,
    pub study_name: String,
    pub shards: usize,
    pub out: PathBuf,
    pub partition: Option<String>,
    pub gres: Option<String>,
    pub time: Option<String>,
    /// `gpu` or `cpu`.
    pub backend: String,
    /// The rollmap binary the jobs run.
    pub rollmap: PathBuf,
}

/// The shard folder of array task `i`.
pub fn shard_dir(out: &Path, i: usize) -> PathBuf {
    out.join(format!("shard-{i}"))
}

fn quote(p: &Path) -> String {
    let s = p.display().to_string();
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn header(o: &SlurmOptions, name: &str, log: &str) -> String {
    let mut s = String::from("#!/bin/bash\n");
    writeln!(s, "#SBATCH --job-name={name}").unwrap();
    writeln!(s, "#SBATCH --output={}", o.out.join("logs").join(log).display()).unwrap();
    if let Some(p) = &o.partition {
        writeln!(s, "#SBATCH --partition={p}").unwrap();
    }
    if let Some(t) = &o.time {
        writeln!(s, "#SBATCH --time={t}").unwrap();
    }
    s
}

/// The array job: task i runs shard i/N into shard-i/.
pub fn array_script(o: &SlurmOptions) -> String {
    let mut s = header(o, &format!("rollmap-{}", o.study_name), "shard-%a.out");
    writeln!(s, "#SBATCH --array=0-{}", o.shards - 1).unwrap();
    if let Some(g) = &o.gres {
        writeln!(s, "#SBATCH --gres={g}").unwrap();
    }
    writeln!(s, "# One shard of study {} per array task; rerunning a task resumes its checkpoint.", o.study_name).unwrap();
    writeln!(s, "set -euo pipefail").unwrap();
    writeln!(s, ": \"${{SLURM_ARRAY_TASK_ID:?run this script with sbatch (it is an array job)}}\"").unwrap();
    writeln!(
        s,
        "exec {} study {} --shard \"${{SLURM_ARRAY_TASK_ID}}/{}\" --out {}/shard-\"${{SLURM_ARRAY_TASK_ID}}\" --backend {} --no-check",
        quote(&o.rollmap),
        quote(&o.study_file),
        o.shards,
        quote(&o.out),
        o.backend
    )
    .unwrap();
    s
}

/// The merge job: all shard folders into map/.
pub fn merge_script(o: &SlurmOptions) -> String {
    let mut s = header(o, &format!("rollmap-{}-merge", o.study_name), "merge.out");
    writeln!(s, "# Merges the {} shards of study {} into map/ (runs after the whole array succeeded).", o.shards, o.study_name).unwrap();
    writeln!(s, "set -euo pipefail").unwrap();
    let dirs: Vec<String> = (0..o.shards).map(|i| quote(&shard_dir(&o.out, i))).collect();
    writeln!(s, "exec {} merge {} --out {}", quote(&o.rollmap), dirs.join(" "), quote(&o.out.join("map"))).unwrap();
    s
}

/// Submits the array, then the merge with `--dependency=afterok` on it.
pub fn submit_script(o: &SlurmOptions) -> String {
    let mut s = String::from("#!/bin/bash\n");
    writeln!(s, "# Submits the study array and its dependent merge job. Prints both job ids.").unwrap();
    writeln!(s, "set -euo pipefail").unwrap();
    writeln!(s, "cd {}", quote(&o.out)).unwrap();
    writeln!(s, "array=$(sbatch --parsable study-array.sbatch)").unwrap();
    writeln!(s, "array=${{array%%;*}}").unwrap();
    writeln!(s, "merge=$(sbatch --parsable --dependency=afterok:\"$array\" merge.sbatch)").unwrap();
    writeln!(s, "merge=${{merge%%;*}}").unwrap();
    writeln!(s, "echo \"array $array merge $merge\"").unwrap();
    s
}

/// Writes study-array.sbatch, merge.sbatch, submit.sh and logs/ into `o.out`.
pub fn write_scripts(o: &SlurmOptions) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(o.out.join("logs")).with_context(|| format!("creating {}", o.out.display()))?;
    let files = [("study-array.sbatch", array_script(o)), ("merge.sbatch", merge_script(o)), ("submit.sh", submit_script(o))];
    let mut out = vec![];
    for (name, text) in files {
        let p = o.out.join(name);
        crate::io::output::write_atomic(&p, text.as_bytes())?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755))?;
        }
        out.push(p);
    }
    Ok(out)
}
