//! Sharding a batch over an array-job engine: shard I of N runs every N-th job of
//! the manifest (jobs I, I + N, I + 2N, …, counted from 0).
//!
//! The shard comes from `--shard I/N`, else from the environment: SLURM job arrays
//! (`SLURM_ARRAY_TASK_ID`, `SLURM_ARRAY_TASK_COUNT`, and `SLURM_ARRAY_TASK_MIN` /
//! `SLURM_ARRAY_TASK_STEP` when the array does not start at 0 or steps), or a
//! Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, with the count from
//! `--shard-count`, which also overrides SLURM's count).

use std::fmt;

use crate::{Error, Result};

/// One shard of a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard's index, `0..count`.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

fn number(what: &str, s: &str) -> Result<usize> {
    s.trim()
        .parse::<usize>()
        .map_err(|_| Error::Usage(format!("{what}: {s:?} is not a whole number")))
}

impl Shard {
    /// The whole batch as one shard.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// A shard, checked: `index < count`.
    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 || index >= count {
            return Err(Error::Usage(format!(
                "shard {index}/{count}: the index must be below the count (0 ≤ I < N)"
            )));
        }
        Ok(Shard { index, count })
    }

    /// Parses `I/N` (`--shard`).
    pub fn parse(s: &str) -> Result<Shard> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| Error::Usage(format!("--shard {s:?}: expected I/N, e.g. 0/4")))?;
        Shard::new(number("--shard", i)?, number("--shard", n)?)
    }

    /// The shard from the command line or the environment (see the module docs):
    /// `flag` (`--shard`), else SLURM's array variables, else Kubernetes'
    /// `JOB_COMPLETION_INDEX`; `count` is `--shard-count`. `None`: not sharded.
    pub fn resolve(
        flag: Option<&str>,
        count: Option<usize>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Option<Shard>> {
        if let Some(s) = flag {
            let shard = Shard::parse(s)?;
            if let Some(n) = count.filter(|&n| n != shard.count) {
                return Err(Error::Usage(format!(
                    "--shard {s} and --shard-count {n} disagree"
                )));
            }
            return Ok(Some(shard));
        }
        if let Some(id) = env("SLURM_ARRAY_TASK_ID") {
            let id = number("SLURM_ARRAY_TASK_ID", &id)?;
            let min = env("SLURM_ARRAY_TASK_MIN")
                .map(|v| number("SLURM_ARRAY_TASK_MIN", &v))
                .transpose()?
                .unwrap_or(0);
            let step = env("SLURM_ARRAY_TASK_STEP")
                .map(|v| number("SLURM_ARRAY_TASK_STEP", &v))
                .transpose()?
                .unwrap_or(1)
                .max(1);
            let n = match count {
                Some(n) => n,
                None => number(
                    "SLURM_ARRAY_TASK_COUNT",
                    &env("SLURM_ARRAY_TASK_COUNT").ok_or_else(|| {
                        Error::Usage(
                            "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not: \
                             give --shard-count"
                                .into(),
                        )
                    })?,
                )?,
            };
            let offset = id.checked_sub(min).ok_or_else(|| {
                Error::Usage(format!(
                    "SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"
                ))
            })?;
            return Shard::new(offset / step, n).map(Some);
        }
        if let Some(i) = env("JOB_COMPLETION_INDEX") {
            let i = number("JOB_COMPLETION_INDEX", &i)?;
            let n = count.ok_or_else(|| {
                Error::Usage(
                    "JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job): give the \
                     job's completions as --shard-count"
                        .into(),
                )
            })?;
            return Shard::new(i, n).map(Some);
        }
        match count {
            Some(_) => Err(Error::Usage(
                "--shard-count without a shard index (--shard I/N, SLURM_ARRAY_TASK_ID or \
                 JOB_COMPLETION_INDEX)"
                    .into(),
            )),
            None => Ok(None),
        }
    }

    /// Whether job `index` (position in the manifest) belongs to this shard.
    pub fn owns(&self, index: usize) -> bool {
        index % self.count == self.index
    }

    /// The stem of this shard's summary files: `summary` for the whole batch,
    /// `summary-shard-I-of-N` for a shard.
    pub fn summary_stem(this: Option<Shard>) -> String {
        match this {
            None => "summary".into(),
            Some(s) => format!("summary-shard-{}-of-{}", s.index, s.count),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env_of(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn flag_then_slurm_then_kubernetes() {
        let none = env_of(&[]);
        assert_eq!(Shard::resolve(None, None, &none).unwrap(), None);
        assert_eq!(
            Shard::resolve(Some("2/5"), None, &none).unwrap(),
            Some(Shard { index: 2, count: 5 })
        );
        let slurm = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::resolve(None, None, &slurm).unwrap(),
            Some(Shard { index: 3, count: 4 })
        );
        assert_eq!(
            Shard::resolve(Some("0/2"), None, &slurm).unwrap(),
            Some(Shard { index: 0, count: 2 })
        );
        let slurm1 = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]);
        assert_eq!(
            Shard::resolve(None, None, &slurm1).unwrap(),
            Some(Shard { index: 3, count: 5 })
        );
        let k8s = env_of(&[("JOB_COMPLETION_INDEX", "1")]);
        assert_eq!(
            Shard::resolve(None, Some(3), &k8s).unwrap(),
            Some(Shard { index: 1, count: 3 })
        );
        assert!(Shard::resolve(None, None, &k8s).is_err());
    }

    #[test]
    fn bad_shards_are_refused() {
        let none = env_of(&[]);
        for s in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(Shard::resolve(Some(s), None, &none).is_err(), "{s}");
        }
        assert!(Shard::resolve(Some("1/3"), Some(4), &none).is_err());
        assert!(Shard::resolve(None, Some(4), &none).is_err());
        let bad = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "9"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert!(Shard::resolve(None, None, &bad).is_err());
    }

    #[test]
    fn shards_partition_the_jobs() {
        let n = 4;
        let mut seen = [0; 23];
        for i in 0..n {
            let s = Shard::new(i, n).unwrap();
            for (j, c) in seen.iter_mut().enumerate() {
                if s.owns(j) {
                    *c += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        assert_eq!(Shard::summary_stem(None), "summary");
        assert_eq!(
            Shard::summary_stem(Some(Shard { index: 1, count: 3 })),
            "summary-shard-1-of-3"
        );
    }
}
