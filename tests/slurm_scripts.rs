//! The Slurm scripts `rollmap slurm` writes, without a cluster: shard
//! arithmetic covers every cell exactly once, and the scripts say what they
//! must. (scripts/slurm-integration.sh runs them on a real Slurm in .ci/run.)

use rollmap::study::search::{all_cells, Shard};
use rollmap::study::slurm::{array_script, merge_script, submit_script, SlurmOptions};
use rollmap::study::spec::Study;
use std::path::PathBuf;

fn quick() -> Study {
    Study::load(&PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/quick.toml"))).unwrap()
}

#[test]
fn shards_cover_every_cell_exactly_once() {
    let cells = all_cells(&quick());
    for n in [1, 2, 3, 4, 7, cells.len()] {
        let mut count = vec![0; cells.len()];
        for i in 0..n {
            for c in cells.iter().filter(|c| Shard { i, n }.contains(c)) {
                count[c.index] += 1;
            }
        }
        assert!(count.iter().all(|&k| k == 1), "N = {n}: {count:?}");
        // Balanced: an array task's share of the work differs from another's by one cell at most.
        let sizes: Vec<usize> = (0..n).map(|i| cells.iter().filter(|c| Shard { i, n }.contains(c)).count()).collect();
        let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        assert!(hi - lo <= 1 && *lo > 0, "N = {n}: shard sizes {sizes:?}");
    }
}

#[test]
fn scripts_run_one_shard_per_array_task_and_merge_after_the_array() {
    let o = SlurmOptions {
        study_file: "/data/studies/quick.toml".into(),
        study_name: "quick".into(),
        shards: 4,
        out: "/scratch/run".into(),
        partition: Some("gpu".into()),
        gres: Some("gpu:1".into()),
        time: Some("01:00:00".into()),
        backend: "gpu".into(),
        rollmap: "/opt/rollmap/bin/rollmap".into(),
    };
    let a = array_script(&o);
    for needle in [
        "#SBATCH --array=0-3",
        "#SBATCH --gres=gpu:1",
        "#SBATCH --partition=gpu",
        "#SBATCH --time=01:00:00",
        "--shard \"${SLURM_ARRAY_TASK_ID}/4\"",
        "shard-\"${SLURM_ARRAY_TASK_ID}\"",
        "'/data/studies/quick.toml'",
    ] {
        assert!(a.contains(needle), "array script lacks {needle}:\n{a}");
    }
    let m = merge_script(&o);
    assert!(
        m.contains(
            "merge '/scratch/run/shard-0' '/scratch/run/shard-1' '/scratch/run/shard-2' '/scratch/run/shard-3' --out '/scratch/run/map'"
        ),
        "{m}"
    );
    assert!(!m.contains("--gres"), "the merge needs no GPU");
    let s = submit_script(&o);
    assert!(s.contains("sbatch --parsable study-array.sbatch") && s.contains("--dependency=afterok:\"$array\" merge.sbatch"), "{s}");
}
