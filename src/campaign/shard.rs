//! Shards: one process's slice of a campaign's run indices.
//!
//! Shard `K` of `N` (K from 0) runs the indices `[⌊K·R/N⌋, ⌊(K+1)·R/N⌋)` of an `R`-run campaign:
//! contiguous, disjoint, together exactly `0..R`, and no two differ in size by more than one.
//! `--shard auto` takes K and N from the scheduler's environment: a Slurm job array
//! (`SLURM_ARRAY_TASK_ID` less `SLURM_ARRAY_TASK_MIN`, and `SLURM_ARRAY_TASK_COUNT`) or a
//! Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, and `EHC_SHARD_COUNT`, which the manifest sets
//! to the Job's `completions`: Kubernetes does not pass that number to the pod).
use std::ops::Range;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// One slice of a campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// `K/N`, `0 <= K < N`.
    pub fn parse(text: &str) -> Result<Self> {
        let (k, n) = text
            .split_once('/')
            .with_context(|| format!("--shard `{text}`: expected K/N (shard K of N, K from 0) or auto"))?;
        let k: usize =
            k.trim().parse().with_context(|| format!("--shard `{text}`: K is not a whole number"))?;
        let n: usize =
            n.trim().parse().with_context(|| format!("--shard `{text}`: N is not a whole number"))?;
        Self::new(k, n).with_context(|| format!("--shard `{text}`"))
    }

    fn new(index: usize, count: usize) -> Result<Self> {
        if count == 0 {
            bail!("the number of shards must be at least 1");
        }
        if index >= count {
            bail!("shard {index} does not exist: shards are numbered 0 to {}", count - 1);
        }
        Ok(Self { index, count })
    }

    /// The shard the scheduler gave this process, from `env` (a Slurm array task or a
    /// Kubernetes Indexed Job's pod).
    pub fn from_env(env: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let number = |key: &str| -> Result<Option<usize>> {
            env(key)
                .map(|v| {
                    v.trim()
                        .parse::<usize>()
                        .with_context(|| format!("--shard auto: {key}=`{v}` is not a whole number"))
                })
                .transpose()
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let count = number("SLURM_ARRAY_TASK_COUNT")?
                .context("--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not")?;
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let max = number("SLURM_ARRAY_TASK_MAX")?;
            if let Some(max) = max
                && max + 1 - min != count
            {
                bail!(
                    "--shard auto: the Slurm array {min}-{max} has gaps or a step ({count} tasks); \
                     submit it as --array=0-{}",
                    count.saturating_sub(1)
                );
            }
            let index = id
                .checked_sub(min)
                .context("--shard auto: SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?;
            return Self::new(index, count).context("--shard auto (Slurm array)");
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = number("EHC_SHARD_COUNT")?.context(
                "--shard auto: JOB_COMPLETION_INDEX is set but EHC_SHARD_COUNT is not (set it to the Job's completions)",
            )?;
            return Self::new(index, count).context("--shard auto (Kubernetes Indexed Job)");
        }
        bail!(
            "--shard auto: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX \
             (a Kubernetes Indexed Job) is set; give --shard K/N"
        )
    }

    /// The run indices of this shard of an `runs`-run campaign.
    pub fn range(&self, runs: usize) -> Range<usize> {
        let at = |k: usize| (k as u128 * runs as u128 / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_run_once_and_balance() {
        for runs in [0, 1, 7, 8, 100, 1001] {
            for count in [1, 2, 3, 4, 7, 16] {
                let mut next = 0;
                for index in 0..count {
                    let r = Shard { index, count }.range(runs);
                    assert_eq!(r.start, next, "{runs} runs, shard {index}/{count}");
                    assert!(r.len().abs_diff(runs / count) <= 1);
                    next = r.end;
                }
                assert_eq!(next, runs);
            }
        }
    }

    #[test]
    fn parse_and_environment() {
        assert_eq!(Shard::parse("3/4").unwrap(), Shard { index: 3, count: 4 });
        for bad in ["4/4", "1/0", "x/2", "2", "-1/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(key, _)| *key == k).map(|(_, v)| v.to_string())
        };
        let slurm: &[(&str, &str)] = &[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("SLURM_ARRAY_TASK_MAX", "6"),
        ];
        assert_eq!(Shard::from_env(env(slurm)).unwrap(), Shard { index: 2, count: 4 });
        let k8s: &[(&str, &str)] = &[("JOB_COMPLETION_INDEX", "1"), ("EHC_SHARD_COUNT", "3")];
        assert_eq!(Shard::from_env(env(k8s)).unwrap(), Shard { index: 1, count: 3 });
        let stepped: &[(&str, &str)] = &[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "2"),
        ];
        assert!(format!("{:#}", Shard::from_env(env(stepped)).unwrap_err()).contains("gaps"));
        let none = Shard::from_env(env(&[])).unwrap_err().to_string();
        assert!(none.contains("SLURM_ARRAY_TASK_ID") && none.contains("JOB_COMPLETION_INDEX"), "{none}");
        let k8s_no_count: &[(&str, &str)] = &[("JOB_COMPLETION_INDEX", "1")];
        assert!(Shard::from_env(env(k8s_no_count)).unwrap_err().to_string().contains("EHC_SHARD_COUNT"));
    }
}
