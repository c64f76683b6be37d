//! Shards and checkpoints, for every kind of study (a map study, a sensing
//! study): a part of the work (`--shard i/N`: items with index % N == i),
//! the checkpoint a run resumes from (written atomically after each batch),
//! and the checks a merge makes of a set of shard folders.

use super::search::Cell;
use anyhow::{bail, Context, Result};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A part of the work: grid cells (or ensemble members) with index % n == i.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
pub struct Shard {
    pub i: usize,
    pub n: usize,
}

impl Shard {
    pub fn parse(s: &str) -> Result<Self> {
        let (i, n) = s.split_once('/').with_context(|| format!("--shard `{s}`: expected i/N, e.g. 0/4"))?;
        let (i, n): (usize, usize) =
            (i.trim().parse().context("--shard: i is not a number")?, n.trim().parse().context("--shard: N is not a number")?);
        if n == 0 || i >= n {
            bail!("--shard {s}: need N >= 1 and 0 <= i < N (shards are numbered from 0, like Slurm array task ids 0..N-1)");
        }
        Ok(Shard { i, n })
    }
    pub fn whole() -> Self {
        Shard { i: 0, n: 1 }
    }
    /// Whether the grid cell (or ensemble member) of `index` is this shard's.
    pub fn contains_index(&self, index: usize) -> bool {
        index % self.n == self.i
    }
    pub fn contains(&self, cell: &Cell) -> bool {
        self.contains_index(cell.index)
    }
}

/// The checkpoint `name` in `dir`, if there is one.
pub fn load_checkpoint<C: DeserializeOwned>(dir: &Path, name: &str) -> Result<Option<C>> {
    let f = dir.join(name);
    if !f.is_file() {
        return Ok(None);
    }
    let bytes = std::fs::read(&f).with_context(|| format!("reading {}", f.display()))?;
    Ok(Some(serde_json::from_slice(&bytes).with_context(|| format!("{}: unreadable checkpoint (delete it to start over)", f.display()))?))
}

/// Writes the checkpoint `name` into `dir` atomically.
pub fn save_checkpoint<C: Serialize>(dir: &Path, name: &str, c: &C) -> Result<()> {
    crate::io::output::write_atomic(&dir.join(name), &serde_json::to_vec(c)?)
}

/// A run may resume from a checkpoint only of the same study (fingerprint) and shard.
pub fn check_resume(dir: &Path, have_fingerprint: &str, have: Shard, want_fingerprint: &str, want: Shard) -> Result<()> {
    if have_fingerprint != want_fingerprint {
        bail!(
            "{}: holds a different study (fingerprint {have_fingerprint} vs {want_fingerprint}): the study file, vehicle or rollmap changed; use another --out or delete the folder",
            dir.display()
        );
    }
    if have != want {
        bail!("{}: holds shard {}/{}, not {}/{}", dir.display(), have.i, have.n, want.i, want.n);
    }
    Ok(())
}

/// What a shard folder says of itself, for the merge.
pub struct ShardPart {
    pub dir: PathBuf,
    pub study: String,
    pub fingerprint: String,
    pub shard: Shard,
    pub complete: bool,
    /// How far an incomplete shard got, for the error (e.g. ` (12 of 40 instances)`).
    pub progress: String,
}

/// The checks a merge makes: at least one folder, every folder complete and
/// of the same study and N, each shard 0..N once.
pub fn check_shard_set(parts: &[ShardPart]) -> Result<()> {
    let first = parts.first().context("merge: no shard folders given")?;
    for p in parts {
        if !p.complete {
            bail!(
                "{}: shard {}/{} is not complete{}: rerun it with the same --shard {}/{} to resume",
                p.dir.display(),
                p.shard.i,
                p.shard.n,
                p.progress,
                p.shard.i,
                p.shard.n
            );
        }
        if p.fingerprint != first.fingerprint {
            bail!(
                "{}: shard of a different study ({} `{}`) than {} ({} `{}`)",
                p.dir.display(),
                p.study,
                p.fingerprint,
                first.dir.display(),
                first.study,
                first.fingerprint
            );
        }
        if p.shard.n != first.shard.n {
            bail!("{}: shard {}/{} does not match {}/{}", p.dir.display(), p.shard.i, p.shard.n, first.shard.i, first.shard.n);
        }
    }
    let n = first.shard.n;
    let mut seen = vec![0; n];
    for p in parts {
        seen[p.shard.i] += 1;
    }
    if let Some(k) = (0..n).find(|&k| seen[k] > 1) {
        bail!("merge: shard {k}/{n} given more than once");
    }
    let missing: Vec<String> = (0..n).filter(|&k| seen[k] == 0).map(|k| format!("{k}/{n}")).collect();
    if !missing.is_empty() {
        bail!("merge: missing shard(s) {}", missing.join(", "));
    }
    Ok(())
}
