//! `--shard K/N` and `--shard auto`: which shard this process runs, from
//! the command line or from Slurm array / Kubernetes Indexed Job variables.
//! The split itself is the sweep's ([`crate::sweep::shard`]).

use crate::error::{Error, Result};
use crate::sweep::shard::Shard;

/// The option every error of this module is about.
const ARGUMENT: &str = "--shard";

/// `return Err(`[`Error::InvalidArgument`]`)` of `--shard`, with a `format!` message.
macro_rules! invalid {
    ($($arg:tt)*) => {
        return Err(Error::invalid_argument(ARGUMENT, format!($($arg)*)))
    };
}

/// The whole number `text` of `what`: "--shard K = \"x\" is not a whole
/// number >= 0: invalid digit found in string" when it is not one.
fn number(what: &str, text: &str) -> Result<usize, String> {
    text.trim()
        .parse()
        .map_err(|e| format!("{what} = {text:?} is not a whole number >= 0: {e}"))
}

/// [`number`] of a `--shard K/N` part.
fn part(what: &str, text: &str) -> Result<usize> {
    number(what, text).map_err(|e| Error::invalid_argument(ARGUMENT, e))
}

/// [`number`] of a scheduler variable, for `--shard auto`.
fn variable(name: &str, text: &str) -> Result<usize> {
    number(name, text).map_err(|e| Error::invalid_argument(ARGUMENT, format!("--shard auto: {e}")))
}

/// Parses `--shard` (`K/N` or `auto`) with `--shards N`; `env` reads the
/// environment (a parameter so that tests need not set variables).
pub fn parse(
    spec: &str,
    shards: Option<usize>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Shard> {
    let shard = if spec == "auto" {
        from_env(shards, env)?
    } else {
        let Some((k, n)) = spec.split_once('/') else {
            invalid!("--shard {spec}: expected K/N (e.g. 0/4, counting from 0) or auto");
        };
        let shard = Shard {
            index: part("--shard K", k)?,
            count: part("--shard N", n)?,
        };
        if let Some(s) = shards
            && s != shard.count
        {
            invalid!("--shard {spec} and --shards {s} disagree on the number of shards");
        }
        shard
    };
    if shard.count == 0 {
        invalid!("--shard: the number of shards must be at least 1");
    }
    if shard.index >= shard.count {
        invalid!(
            "--shard: shard index {} is out of range for {} shards (indexes count from 0 to {})",
            shard.index,
            shard.count,
            shard.count - 1
        );
    }
    Ok(shard)
}

fn from_env(shards: Option<usize>, env: &dyn Fn(&str) -> Option<String>) -> Result<Shard> {
    let slurm = env("SLURM_ARRAY_TASK_ID");
    let k8s = env("JOB_COMPLETION_INDEX");
    match (slurm, k8s) {
        (Some(_), Some(_)) => invalid!(
            "--shard auto: both SLURM_ARRAY_TASK_ID (Slurm) and JOB_COMPLETION_INDEX (Kubernetes) are set; \
             give the shard explicitly with --shard K/N"
        ),
        (Some(id), None) => {
            let need = |name: &str| -> Result<usize> {
                let Some(v) = env(name) else {
                    invalid!(
                        "--shard auto: SLURM_ARRAY_TASK_ID is set but {name} is not \
                         (is this a job array? submit with sbatch --array=0-N)"
                    );
                };
                variable(name, &v)
            };
            let id = variable("SLURM_ARRAY_TASK_ID", &id)?;
            let min = need("SLURM_ARRAY_TASK_MIN")?;
            let step = need("SLURM_ARRAY_TASK_STEP")?;
            let count = need("SLURM_ARRAY_TASK_COUNT")?;
            if step == 0 || id < min || (id - min) % step != 0 {
                invalid!(
                    "--shard auto: inconsistent Slurm array variables: SLURM_ARRAY_TASK_ID={id} is not \
                     SLURM_ARRAY_TASK_MIN={min} plus a multiple of SLURM_ARRAY_TASK_STEP={step} \
                     (raceway needs a regular array such as --array=0-15 or 1-31:2)"
                );
            }
            let index = (id - min) / step;
            if index >= count {
                invalid!(
                    "--shard auto: inconsistent Slurm array variables: task {id} is number {index} from \
                     SLURM_ARRAY_TASK_MIN={min} in steps of {step}, but SLURM_ARRAY_TASK_COUNT={count}"
                );
            }
            if let Some(max) = env("SLURM_ARRAY_TASK_MAX") {
                let max = variable("SLURM_ARRAY_TASK_MAX", &max)?;
                if max < min || (max - min) / step + 1 != count {
                    invalid!(
                        "--shard auto: inconsistent Slurm array variables: MIN={min}, MAX={max}, \
                         STEP={step} make {} tasks but SLURM_ARRAY_TASK_COUNT={count} \
                         (raceway needs a regular array without gaps)",
                        if max < min { 0 } else { (max - min) / step + 1 }
                    );
                }
            }
            if let Some(s) = shards
                && s != count
            {
                invalid!(
                    "--shard auto: --shards {s} disagrees with SLURM_ARRAY_TASK_COUNT={count}"
                );
            }
            Ok(Shard { index, count })
        }
        (None, Some(index)) => {
            let index = variable("JOB_COMPLETION_INDEX", &index)?;
            let Some(count) = shards else {
                invalid!(
                    "--shard auto: JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job) but the number of \
                     shards is not: pass --shards N (the Job's spec.completions)"
                );
            };
            Ok(Shard { index, count })
        }
        (None, None) => invalid!(
            "--shard auto: no scheduler variables found: expected SLURM_ARRAY_TASK_ID, \
             SLURM_ARRAY_TASK_MIN, SLURM_ARRAY_TASK_STEP and SLURM_ARRAY_TASK_COUNT (a Slurm job array) \
             or JOB_COMPLETION_INDEX with --shards N (a Kubernetes Indexed Job)"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: BTreeMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn explicit_shards() {
        let none = env(&[]);
        assert_eq!(
            parse("2/4", None, &none).unwrap(),
            Shard { index: 2, count: 4 }
        );
        assert!(
            parse("4/4", None, &none)
                .unwrap_err()
                .to_string()
                .contains("out of range")
        );
        assert!(parse("0/0", None, &none).is_err());
        assert!(parse("1-4", None, &none).is_err());
        assert!(parse("1/4", Some(3), &none).is_err());
    }

    #[test]
    fn slurm_shard_is_offset_by_min_and_step() {
        let e = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_MAX", "9"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]);
        assert_eq!(
            parse("auto", None, &e).unwrap(),
            Shard { index: 3, count: 5 }
        );
        let e = env(&[
            ("SLURM_ARRAY_TASK_ID", "8"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]);
        assert!(
            parse("auto", None, &e)
                .unwrap_err()
                .to_string()
                .contains("inconsistent")
        );
        let e = env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_MIN", "0")]);
        assert!(
            parse("auto", None, &e)
                .unwrap_err()
                .to_string()
                .contains("SLURM_ARRAY_TASK_STEP")
        );
        let e = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MAX", "5"),
        ]);
        assert!(parse("auto", None, &e).is_err());
    }

    #[test]
    fn kubernetes_needs_shards() {
        let e = env(&[("JOB_COMPLETION_INDEX", "2")]);
        assert!(
            parse("auto", None, &e)
                .unwrap_err()
                .to_string()
                .contains("--shards")
        );
        assert_eq!(
            parse("auto", Some(3), &e).unwrap(),
            Shard { index: 2, count: 3 }
        );
        assert!(parse("auto", Some(2), &e).is_err());
        assert!(
            parse("auto", None, &env(&[]))
                .unwrap_err()
                .to_string()
                .contains("no scheduler")
        );
    }
}
