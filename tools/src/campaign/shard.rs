//! Which part of a campaign one invocation runs: `--shard I/N` takes every N-th run
//! from the I-th on (1-based; run k belongs to shard k mod N + 1), so that the shards
//! of a job array split the grid evenly whatever its order. `--shard auto` takes I and
//! N from the scheduler's environment:
//!
//! | form | I | N |
//! |---|---|---|
//! | `auto` under Slurm | `SLURM_ARRAY_TASK_ID` − `SLURM_ARRAY_TASK_MIN` + 1 | `SLURM_ARRAY_TASK_COUNT` (the array must be contiguous) |
//! | `auto/N` under Slurm | `SLURM_ARRAY_TASK_ID` (the array is `--array=1-N`, or part of it) | N |
//! | `auto/N` in a Kubernetes Indexed Job | `JOB_COMPLETION_INDEX` + 1 (the index is 0-based) | N (the Job's `completions`) |
//!
//! Slurm wins when both are set. `auto/N` is what `amb campaign submit` writes: a
//! re-submission of some shards only (`--array=2,3`) keeps their numbers.

/// One shard of a campaign: (I, N), 1 ≤ I ≤ N.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Whether run `k` (0-based campaign index) is in this shard.
    pub fn contains(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }

    /// The shard of run `k` among `count`.
    pub fn of(k: usize, count: usize) -> Shard {
        Shard {
            index: k % count + 1,
            count,
        }
    }

    pub fn pair(&self) -> (usize, usize) {
        (self.index, self.count)
    }
}

/// Why `--shard` cannot be resolved.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    #[error("--shard `{0}`: I/N with 1 ≤ I ≤ N, `auto` or `auto/N`")]
    Syntax(String),
    #[error(
        "--shard auto: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX \
         (a Kubernetes Indexed Job) is set"
    )]
    NoScheduler,
    #[error("--shard {form}: {var}=`{value}` is not a whole number")]
    BadVariable {
        form: String,
        var: &'static str,
        value: String,
    },
    #[error(
        "--shard auto: JOB_COMPLETION_INDEX gives the index but not the count; \
         pass the Job's completions as --shard auto/N"
    )]
    NeedsCount,
    #[error(
        "--shard auto: the array is not contiguous (tasks {min}–{max}, {count} of them); \
         pass the shard count as --shard auto/N"
    )]
    NotContiguous {
        min: usize,
        max: usize,
        count: usize,
    },
    #[error("--shard {form}: shard {index} of {count} is out of range (1 ≤ I ≤ N; Slurm arrays for auto/N are --array=1-N)")]
    OutOfRange {
        form: String,
        index: i64,
        count: usize,
    },
}

/// The environment `auto` reads (a function, for the tests).
pub type Env<'a> = &'a dyn Fn(&str) -> Option<String>;

/// `I/N`, `auto` or `auto/N`, resolved against `env`.
pub fn resolve(s: &str, env: Env) -> Result<Shard, ShardError> {
    let s = s.trim();
    let syntax = || ShardError::Syntax(s.to_string());
    let (head, tail) = match s.split_once('/') {
        Some((a, b)) => (a.trim(), Some(b.trim())),
        None => (s, None),
    };
    let count = tail
        .map(|n| n.parse::<usize>().map_err(|_| syntax()))
        .transpose()?;
    if count == Some(0) {
        return Err(syntax());
    }
    if head != "auto" {
        let index: usize = head.parse().map_err(|_| syntax())?;
        let count = count.ok_or_else(syntax)?;
        if index == 0 || index > count {
            return Err(syntax());
        }
        return Ok(Shard { index, count });
    }
    let num = |var: &'static str| -> Result<Option<i64>, ShardError> {
        env(var)
            .map(|v| {
                v.trim()
                    .parse::<i64>()
                    .map_err(|_| ShardError::BadVariable {
                        form: s.to_string(),
                        var,
                        value: v,
                    })
            })
            .transpose()
    };
    let (index, count) = if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        match count {
            Some(n) => (id, n),
            None => {
                let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(1);
                let max = num("SLURM_ARRAY_TASK_MAX")?.unwrap_or(id);
                let n = num("SLURM_ARRAY_TASK_COUNT")?.unwrap_or(max - min + 1);
                if n != max - min + 1 || n < 1 {
                    return Err(ShardError::NotContiguous {
                        min: min.max(0) as usize,
                        max: max.max(0) as usize,
                        count: n.max(0) as usize,
                    });
                }
                (id - min + 1, n as usize)
            }
        }
    } else if let Some(k) = num("JOB_COMPLETION_INDEX")? {
        (k + 1, count.ok_or(ShardError::NeedsCount)?)
    } else {
        return Err(ShardError::NoScheduler);
    };
    if index < 1 || index as usize > count {
        return Err(ShardError::OutOfRange {
            form: s.to_string(),
            index,
            count,
        });
    }
    Ok(Shard {
        index: index as usize,
        count,
    })
}

/// [`resolve`] against the process environment.
pub fn from_arg(s: &str) -> Result<Shard, ShardError> {
    resolve(s, &|k| std::env::var(k).ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    fn sh(index: usize, count: usize) -> Shard {
        Shard { index, count }
    }

    #[test]
    fn explicit_shards_and_their_errors() {
        let none = env(&[]);
        assert_eq!(resolve("2/3", &none), Ok(sh(2, 3)));
        assert_eq!(resolve(" 3 / 3 ", &none), Ok(sh(3, 3)));
        for bad in ["0/3", "4/3", "1/0", "2", "a/3", "1/b", "", "auto/0"] {
            assert!(
                matches!(resolve(bad, &none), Err(ShardError::Syntax(_))),
                "{bad}"
            );
        }
    }

    #[test]
    fn slurm_array_ids_give_the_shard() {
        // sbatch --array=1-3: task 2.
        let e = env(&[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert_eq!(resolve("auto", &e), Ok(sh(2, 3)));
        // A user's 0-based array, --array=0-3: task 0 is shard 1 of 4.
        let e = env(&[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(resolve("auto", &e), Ok(sh(1, 4)));
        // A retry of shards 2 and 3 of 3 (--array=2,3): only auto/N keeps the numbers.
        let e = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "2"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ]);
        assert_eq!(resolve("auto/3", &e), Ok(sh(3, 3)));
        let gappy = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ]);
        assert!(matches!(
            resolve("auto", &gappy),
            Err(ShardError::NotContiguous { .. })
        ));
        let e = env(&[("SLURM_ARRAY_TASK_ID", "4")]);
        assert!(matches!(
            resolve("auto/3", &e),
            Err(ShardError::OutOfRange { index: 4, .. })
        ));
        let e = env(&[("SLURM_ARRAY_TASK_ID", "x")]);
        assert!(matches!(
            resolve("auto", &e),
            Err(ShardError::BadVariable { .. })
        ));
    }

    #[test]
    fn kubernetes_indexed_jobs_need_the_count() {
        let e = env(&[("JOB_COMPLETION_INDEX", "0")]);
        assert_eq!(resolve("auto/5", &e), Ok(sh(1, 5)));
        assert_eq!(resolve("auto", &e), Err(ShardError::NeedsCount));
        let e = env(&[("JOB_COMPLETION_INDEX", "5")]);
        assert!(matches!(
            resolve("auto/5", &e),
            Err(ShardError::OutOfRange { index: 6, .. })
        ));
        assert_eq!(resolve("auto", &env(&[])), Err(ShardError::NoScheduler));
        // Slurm wins when both are set.
        let e = env(&[("JOB_COMPLETION_INDEX", "0"), ("SLURM_ARRAY_TASK_ID", "2")]);
        assert_eq!(resolve("auto/2", &e), Ok(sh(2, 2)));
    }

    #[test]
    fn every_run_is_in_exactly_one_shard() {
        for n in 1..7 {
            for k in 0..50 {
                let inn: Vec<usize> = (1..=n).filter(|&i| sh(i, n).contains(k)).collect();
                assert_eq!(inn, vec![Shard::of(k, n).index]);
            }
        }
    }
}
