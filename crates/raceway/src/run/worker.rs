//! A worker's batch: consecutive cases on one solver workspace, grouped by
//! solver settings and run in SIMD lanes; a solver panic fails its group's
//! cases, not the sweep; a case the stop flag ended has no outcome.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;

use raceway_core::Workspace;

use crate::store::output::{self, CaseFailure, Outcome};
use crate::sweep::Sweep;
use crate::text::panic_message;

/// Runs consecutive cases on this thread's workspace: the cases with the
/// same solver settings (all of them, unless a solver key is an axis) go
/// through [`Workspace::simulate_batch`], which runs fixed-step cases
/// several at a time in SIMD lanes (bitwise the results of running them one
/// by one); each case's `wall_s` is then an equal share of its group's wall
/// time. A panic in the solver fails the cases of its group (and gets a
/// fresh workspace, given `stop` again) instead of the sweep. A case that
/// the stop flag ended ([`raceway_core::CaseError::Stopped`]) is left out:
/// it is neither committed nor failed, and runs again on resume.
pub(super) fn run_batch(
    sweep: &Sweep,
    ids: &[usize],
    ws: &mut Workspace,
    stop: &std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> Vec<Outcome> {
    let mut outcomes: Vec<Option<Outcome>> = ids.iter().map(|_| None).collect();
    let mut groups: Vec<(
        raceway_core::SolverConfig,
        Vec<(usize, raceway_core::CaseParams)>,
    )> = Vec::new();
    for (slot, &id) in ids.iter().enumerate() {
        let start = Instant::now();
        match sweep.case(id) {
            Err(problem) => {
                outcomes[slot] = Some(Outcome {
                    id,
                    wall_s: start.elapsed().as_secs_f64(),
                    result: Err(CaseFailure::Invalid(problem)),
                })
            }
            Ok(case) => match groups.iter_mut().find(|(c, _)| *c == case.config) {
                Some((_, group)) => group.push((slot, case.params)),
                None => groups.push((case.config, vec![(slot, case.params)])),
            },
        }
    }
    for (config, group) in groups {
        let start = Instant::now();
        let params: Vec<&raceway_core::CaseParams> = group.iter().map(|(_, p)| p).collect();
        let results = catch_unwind(AssertUnwindSafe(|| ws.simulate_batch(&params, &config)));
        let share_s = start.elapsed().as_secs_f64() / group.len() as f64;
        // None: stopped.
        let results: Vec<Option<Result<raceway_core::CaseResult, CaseFailure>>> = match results {
            Ok(results) => results
                .into_iter()
                .map(|result| match result {
                    Err(raceway_core::CaseError::Stopped { .. }) => None,
                    result => Some(
                        result
                            .map(|mut r| {
                                if let Some(s) = &mut r.spectrum {
                                    output::truncate_spectrum(s, sweep.output().spectra_max_hz);
                                }
                                r
                            })
                            .map_err(CaseFailure::Case),
                    ),
                })
                .collect(),
            Err(panic) => {
                *ws = Workspace::new();
                ws.set_stop(std::sync::Arc::clone(stop));
                let what = panic_message(&*panic).unwrap_or_else(|| "unknown panic".into());
                group
                    .iter()
                    .map(|_| Some(Err(CaseFailure::Panicked(what.clone()))))
                    .collect()
            }
        };
        for ((slot, _), result) in group.iter().zip(results) {
            outcomes[*slot] = result.map(|result| Outcome {
                id: ids[*slot],
                wall_s: share_s,
                result,
            });
        }
    }
    outcomes.into_iter().flatten().collect()
}
