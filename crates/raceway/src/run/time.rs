//! The run time a run will take, estimated before it starts, and the bound
//! it is held to without `--allow-long`.
//!
//! The estimate is the cases' work in [`crate::sweep::shard::cost`]'s units
//! (integration steps × state size, summed when the cases are validated)
//! times a cost per unit measured on the reference machine
//! ([`NS_PER_UNIT`]: the default case, 1.1 s simulated at RK4's 2.5 µs with
//! 7 inertial balls, 1.01e7 units, takes 57 ms of CPU batched in AVX2 lanes,
//! BENCHMARKS.md). It is an estimate: a machine without AVX2, a lone case
//! (not batched: about twice the CPU) or the adaptive method (steps guessed
//! from the samples) differ, by a small factor, not by orders of magnitude.
//! The wall time is the CPU time shared by the threads, and never less than
//! the largest case (one case runs on one thread).
//!
//! The bound ([`MAX_WALL_S`], a week of wall time on the chosen threads) is
//! there to catch a slip such as `settle_s = 1e9` (about 1.7 years of one thread), not to
//! judge a design: an overnight design of experiments, a 10⁷-case sweep on
//! a many-core node or one case with `settle_s = 100` (5 s) are far below
//! it. It counts wall time, not CPU time, so that a big machine (or a
//! shard) is not refused what it would finish in hours.

use crate::error::{Error, Result};
use crate::sweep::Sweep;
use crate::text::count;
pub use crate::text::fmt_duration;

/// CPU time per unit of work, ns (see the module docs).
pub const NS_PER_UNIT: f64 = 5.7;
/// The longest estimated wall time a run may have without `--allow-long`,
/// s: a week.
pub const MAX_WALL_S: f64 = 7.0 * 24.0 * 3600.0;

/// A run's estimated time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeEstimate {
    /// Worker threads the estimate is for.
    pub threads: usize,
    /// CPU time of the cases run, s.
    pub cpu_s: f64,
    /// Wall time on `threads` threads, s.
    pub wall_s: f64,
}

/// The estimated time of running `cases` of `sweep`'s cases (all of them,
/// or a shard's: a share of the work in proportion) on `threads` threads.
pub fn estimate(sweep: &Sweep, cases: usize, threads: usize) -> TimeEstimate {
    let share = cases as f64 / sweep.case_count().max(1) as f64;
    let cpu_s = sweep.work().total * share.min(1.0) * NS_PER_UNIT * 1e-9;
    let largest_s = if cases > 0 {
        sweep.work().largest * NS_PER_UNIT * 1e-9
    } else {
        0.0
    };
    let threads = threads.max(1).min(cases.max(1));
    TimeEstimate {
        threads,
        cpu_s,
        wall_s: (cpu_s / threads as f64).max(largest_s),
    }
}

impl TimeEstimate {
    /// "about 1.2 h of CPU, 36 min on 2 threads (an estimate)"; "under
    /// 0.1 s of CPU, …" for a tiny run (not "about under").
    pub fn describe(&self) -> String {
        let cpu = fmt_duration(self.cpu_s);
        let about = if cpu.starts_with("under") {
            ""
        } else {
            "about "
        };
        format!(
            "{about}{cpu} of CPU, {} on {} (an estimate)",
            fmt_duration(self.wall_s),
            count(self.threads, "thread", "threads")
        )
    }

    /// Above [`MAX_WALL_S`].
    pub fn too_long(&self) -> bool {
        self.wall_s > MAX_WALL_S
    }
}

/// Refuses a run estimated to take longer than [`MAX_WALL_S`] unless
/// `allow_long`, naming the estimate, the bound, what makes it long and the
/// flag.
pub fn check(sweep: &Sweep, est: &TimeEstimate, allow_long: bool) -> Result<()> {
    if allow_long || !est.too_long() {
        return Ok(());
    }
    let message = format!(
        "sweep {}: this run would take {}, more than the bound of {} of wall time; nothing was \
         run. The time is the simulated time (settle_s + record_s) over the step, times the \
         cases: check `settle_s`, `record_s` and `step_s` for a slip (e.g. settle_s = 1e9), or \
         split the sweep into shards (--shard K/N); to run it anyway, add --allow-long",
        sweep.name(),
        est.describe(),
        fmt_duration(MAX_WALL_S)
    );
    Err(Error::TooLong {
        estimated_wall_s: est.wall_s,
        bound_wall_s: MAX_WALL_S,
        message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_case_costs_what_the_benchmarks_measured() {
        let sweep = Sweep::parse("s.toml", "name = \"s\"\n[model]\nspeed_rpm = 600\n").unwrap();
        let est = estimate(&sweep, 1, 1);
        // 57 ms batched in AVX2 lanes (BENCHMARKS.md), to 10 %.
        assert!((est.cpu_s - 0.0574).abs() < 0.006, "{est:?}");
        assert_eq!(est.wall_s, est.cpu_s);
        assert!(check(&sweep, &est, false).is_ok());
    }

    #[test]
    fn a_slip_in_settle_s_is_refused_without_the_flag() {
        let sweep = Sweep::parse(
            "s.toml",
            "name = \"s\"\n[model]\nspeed_rpm = 600\n[solver]\nsettle_s = 1e9\n",
        )
        .unwrap();
        let est = estimate(&sweep, 1, 2);
        assert_eq!(est.threads, 1, "one case runs on one thread");
        assert!(est.too_long(), "{est:?}");
        let e = check(&sweep, &est, false).unwrap_err();
        assert!(
            matches!(e, Error::TooLong { estimated_wall_s, bound_wall_s, .. }
                if estimated_wall_s == est.wall_s && bound_wall_s == MAX_WALL_S),
            "{e}"
        );
        let e = e.to_string();
        for word in [
            "years",
            "7.0 days",
            "settle_s",
            "--allow-long",
            "an estimate",
        ] {
            assert!(e.contains(word), "{word}: {e}");
        }
        assert!(check(&sweep, &est, true).is_ok());
        // 100 s of settling is long, not a slip: seconds.
        let sweep = Sweep::parse(
            "s.toml",
            "name = \"s\"\n[model]\nspeed_rpm = 600\n[solver]\nsettle_s = 100\n",
        )
        .unwrap();
        let est = estimate(&sweep, 1, 1);
        assert!(!est.too_long() && est.cpu_s < 60.0, "{est:?}");
    }
}
