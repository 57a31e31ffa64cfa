//! `--shard K/N` and `--shard auto`: which shard this process runs, from
//! the command line or from Slurm array / Kubernetes Indexed Job variables.
//! The split itself is the sweep's ([`crate::sweep::shard`]).

use anyhow::{Context, Result, bail};

use crate::sweep::shard::Shard;

fn number(what: &str, text: &str) -> Result<usize> {
    text.trim()
        .parse()
        .with_context(|| format!("{what} = {text:?} is not a whole number >= 0"))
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
            bail!("--shard {spec}: expected K/N (e.g. 0/4, counting from 0) or auto");
        };
        let shard = Shard {
            index: number("--shard K", k)?,
            count: number("--shard N", n)?,
        };
        if let Some(s) = shards
            && s != shard.count
        {
            bail!("--shard {spec} and --shards {s} disagree on the number of shards");
        }
        shard
    };
    if shard.count == 0 {
        bail!("--shard: the number of shards must be at least 1");
    }
    if shard.index >= shard.count {
        bail!(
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
        (Some(_), Some(_)) => bail!(
            "--shard auto: both SLURM_ARRAY_TASK_ID (Slurm) and JOB_COMPLETION_INDEX (Kubernetes) are set; \
             give the shard explicitly with --shard K/N"
        ),
        (Some(id), None) => {
            let need = |name: &str| -> Result<usize> {
                let v = env(name).with_context(|| {
                    format!(
                        "--shard auto: SLURM_ARRAY_TASK_ID is set but {name} is not \
                         (is this a job array? submit with sbatch --array=0-N)"
                    )
                })?;
                number(name, &v).map_err(|e| anyhow::anyhow!("--shard auto: {e}"))
            };
            let id = number("SLURM_ARRAY_TASK_ID", &id)
                .map_err(|e| anyhow::anyhow!("--shard auto: {e}"))?;
            let min = need("SLURM_ARRAY_TASK_MIN")?;
            let step = need("SLURM_ARRAY_TASK_STEP")?;
            let count = need("SLURM_ARRAY_TASK_COUNT")?;
            if step == 0 || id < min || (id - min) % step != 0 {
                bail!(
                    "--shard auto: inconsistent Slurm array variables: SLURM_ARRAY_TASK_ID={id} is not \
                     SLURM_ARRAY_TASK_MIN={min} plus a multiple of SLURM_ARRAY_TASK_STEP={step} \
                     (raceway needs a regular array such as --array=0-15 or 1-31:2)"
                );
            }
            let index = (id - min) / step;
            if index >= count {
                bail!(
                    "--shard auto: inconsistent Slurm array variables: task {id} is number {index} from \
                     SLURM_ARRAY_TASK_MIN={min} in steps of {step}, but SLURM_ARRAY_TASK_COUNT={count}"
                );
            }
            if let Some(max) = env("SLURM_ARRAY_TASK_MAX") {
                let max = number("SLURM_ARRAY_TASK_MAX", &max)
                    .map_err(|e| anyhow::anyhow!("--shard auto: {e}"))?;
                if max < min || (max - min) / step + 1 != count {
                    bail!(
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
                bail!("--shard auto: --shards {s} disagrees with SLURM_ARRAY_TASK_COUNT={count}");
            }
            Ok(Shard { index, count })
        }
        (None, Some(index)) => {
            let index = number("JOB_COMPLETION_INDEX", &index)
                .map_err(|e| anyhow::anyhow!("--shard auto: {e}"))?;
            let count = shards.context(
                "--shard auto: JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job) but the number of \
                 shards is not: pass --shards N (the Job's spec.completions)",
            )?;
            Ok(Shard { index, count })
        }
        (None, None) => bail!(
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
