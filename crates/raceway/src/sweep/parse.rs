//! Validation: a parsed [`WireSweep`] checked key by key into a [`Sweep`],
//! every problem collected with its place in the file, then every case's
//! physics checked before anything runs.

use std::ops::Range;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use sha2::{Digest, Sha256};

use crate::sweep::keys::{self, KEYS, Section, Value};
use crate::sweep::wire::{
    FileKind, LineIndex, WireSweep, WireTable, allowed, axis_values, explain_toml_error, scalar,
};
use crate::sweep::{
    Axis, CaseMemory, CaseProblem, CaseWork, FileError, MAX_CASES, Origin, OutputSettings,
    PROGRESS_AFTER, Problem, Sweep, Validation,
};
use crate::text::closest;
use toml::Spanned;

/// Longest sweep name, bytes: it becomes the folder results/<name> (and
/// results/<name>-calibration), and file systems refuse names over 255.
pub const MAX_NAME_LEN: usize = 200;
/// Case errors reported in full before "and N more".
const MAX_CASE_PROBLEMS: usize = 5;
/// Cases validated per parallel task.
const VALIDATION_CHUNK: usize = 4096;
/// Distinct problems a chunk keeps (more than are shown, so that the
/// counts of the shown ones stay exact unless a chunk holds this many
/// different ones first).
const CHUNK_PROBLEMS: usize = 64;
fn progress_after() -> Duration {
    std::env::var("RACEWAY_PROGRESS_AFTER_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(PROGRESS_AFTER, Duration::from_millis)
}

/// Counts `n` more cases with problem `p`: added to the entry with the same
/// detail, else a new entry while `distinct` has fewer than `cap`.
fn add_distinct(distinct: &mut Vec<(CaseProblem, usize)>, p: CaseProblem, n: usize, cap: usize) {
    if let Some((_, m)) = distinct.iter_mut().find(|(q, _)| q.detail == p.detail) {
        *m += n;
    } else if distinct.len() < cap {
        distinct.push((p, n));
    }
}

/// The sweep file `text` read into its wire structs (a TOML or unknown-key
/// problem: the error, placed).
fn read_wire(file: &str, text: &str) -> Result<WireSweep, FileError> {
    from_toml(text, &LineIndex::new(text), file, FileKind::Sweep).map_err(|p| FileError {
        kind: FileKind::Sweep,
        file: file.to_string(),
        problems: vec![p],
    })
}

/// What the validation of one chunk of cases found.
struct ChunkCheck {
    distinct: Vec<(CaseProblem, usize)>,
    failed: usize,
    memory: CaseMemory,
    work: CaseWork,
}

impl Sweep {
    /// Validates cases `ids`: their distinct problems (with counts), how
    /// many failed, and the most memory any of them needs.
    fn check_cases(&self, ids: Range<usize>) -> ChunkCheck {
        let mut check = ChunkCheck {
            distinct: Vec::new(),
            failed: 0,
            memory: CaseMemory::default(),
            work: CaseWork::default(),
        };
        for id in ids {
            match self.case(id) {
                Ok(case) => {
                    let m = &mut check.memory;
                    m.workspace_bytes = m.workspace_bytes.max(case.config.workspace_bytes());
                    m.result_bytes = m.result_bytes.max(case.config.result_bytes());
                    let cost = crate::sweep::shard::case_cost(&case);
                    check.work.total += cost;
                    check.work.largest = check.work.largest.max(cost);
                }
                Err(p) => {
                    check.failed += 1;
                    add_distinct(&mut check.distinct, p, 1, CHUNK_PROBLEMS);
                }
            }
        }
        check
    }
}

/// The sha256 of `bytes` in lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// `bytes` (a digest) in lower-case hex.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `text` read by serde into `T`, or the one problem toml reports, placed
/// and explained (an unknown field gets the allowed ones).
pub(crate) fn from_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    lines: &LineIndex,
    file: &str,
    kind: FileKind,
) -> Result<T, Problem> {
    toml::from_str(text).map_err(|e| Problem {
        at: e.span().map(|s| lines.at(s.start)),
        message: explain_toml_error(e.message().trim(), text, e.span(), file, kind),
    })
}

/// Problems collected with their byte offsets (for file order).
pub(crate) struct Problems<'a> {
    lines: &'a LineIndex,
    pub(crate) list: Vec<(usize, Problem)>,
}

impl<'a> Problems<'a> {
    pub(crate) fn new(lines: &'a LineIndex) -> Problems<'a> {
        Problems {
            lines,
            list: Vec::new(),
        }
    }

    /// One problem at `span` of the file (None: no place).
    pub(crate) fn push(&mut self, span: Option<Range<usize>>, message: String) {
        let at = span.as_ref().map(|s| self.lines.at(s.start));
        let order = span.map_or(usize::MAX, |s| s.start);
        self.list.push((order, Problem { at, message }));
    }
}

/// The hint after "unknown key `word`": the closest key, which is then
/// marked mentioned (presumably meant: no follow-on "missing" error), or
/// else the `allowed` keys.
fn unknown_key_hint(word: &str, mentioned: &mut [bool], allowed: &[&str]) -> String {
    match closest(word, KEYS.iter().map(|key| key.name)) {
        Some(c) => {
            if let Some(j) = keys::index(c) {
                mentioned[j] = true;
            }
            format!("; did you mean `{c}`?")
        }
        None => format!("; allowed keys: {}", allowed.join(", ")),
    }
}

impl Sweep {
    /// Parses and validates the sweep file `text`, named `file` in messages.
    pub fn parse(file: &str, text: &str) -> crate::error::Result<Sweep> {
        Sweep::parse_with_progress(file, text, &|_| {})
    }

    /// [`Sweep::parse`], calling `progress` about once a second while the
    /// cases are validated (first after [`PROGRESS_AFTER`]; never for a
    /// sweep that validates sooner), and once more at the end.
    pub fn parse_with_progress(
        file: &str,
        text: &str,
        progress: &(dyn Fn(&Validation) + Sync),
    ) -> crate::error::Result<Sweep> {
        Ok(Sweep::from_wire(
            file,
            text,
            read_wire(file, text)?,
            Some(progress),
        )?)
    }

    /// The sweep file `text` checked key by key, without validating its
    /// cases' physics: for comparing what two sweeps' cases are
    /// ([`crate::sweep::compare`]), where a 10⁷-case validation would cost
    /// a minute and say nothing new.
    pub(crate) fn parse_structure(file: &str, text: &str) -> Result<Sweep, FileError> {
        Sweep::from_wire(file, text, read_wire(file, text)?, None)
    }

    /// A sweep of the `[model]` and `[solver]` tables of another file
    /// format (a calibration file) that shares them: validated exactly as a
    /// sweep's, with messages placed in `text`. Its one case is the base.
    pub(crate) fn from_model_and_solver(
        file: &str,
        text: &str,
        name: Spanned<String>,
        description: Option<String>,
        model: Option<WireTable>,
        solver: Option<WireTable>,
    ) -> Result<Sweep, FileError> {
        Sweep::from_wire(
            file,
            text,
            WireSweep {
                name,
                description,
                model,
                grid: None,
                sample: None,
                solver,
                output: None,
            },
            Some(&|_| {}),
        )
    }

    fn from_wire(
        file: &str,
        text: &str,
        wire: WireSweep,
        progress: Option<&(dyn Fn(&Validation) + Sync)>,
    ) -> Result<Sweep, FileError> {
        let lines = LineIndex::new(text);
        let fail = |problems: Vec<Problem>| FileError {
            kind: FileKind::Sweep,
            file: file.to_string(),
            problems,
        };
        let mut problems = Problems::new(&lines);
        let name = wire.name.get_ref().clone();
        let name_ok = !name.is_empty()
            && !name.starts_with('.')
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !name_ok {
            problems.push(
                Some(wire.name.span()),
                format!(
                    "`name` = \"{name}\" must be a folder name: letters, digits, '-', '_' and '.', not starting with '.'"
                ),
            );
        } else if name.len() > MAX_NAME_LEN {
            problems.push(
                Some(wire.name.span()),
                format!(
                    "`name` is {} characters long, at most {MAX_NAME_LEN} allowed: it becomes the \
                     folder results/<name> (file systems refuse longer names); shorten it",
                    name.len()
                ),
            );
        }

        let mut base = keys::defaults();
        let mut origin = vec![Origin::Default; KEYS.len()];
        let mut spans: Vec<Option<Range<usize>>> = vec![None; KEYS.len()];
        // Keys written in the file, valid or not (to avoid follow-on errors).
        let mut mentioned = vec![false; KEYS.len()];

        // Fixed values.
        for (section, table) in [
            (Section::Model, &wire.model),
            (Section::Solver, &wire.solver),
        ] {
            let Some(table) = table else { continue };
            for (k, v) in table {
                let Some(i) = keys::index(k.get_ref()) else {
                    let same: Vec<&str> = KEYS
                        .iter()
                        .filter(|key| key.section == section)
                        .map(|key| key.name)
                        .collect();
                    problems.push(
                        Some(k.span()),
                        format!(
                            "unknown key `{}` in {}{}",
                            k.get_ref(),
                            section.table(),
                            unknown_key_hint(k.get_ref(), &mut mentioned, &same)
                        ),
                    );
                    continue;
                };
                let key = &KEYS[i];
                mentioned[i] = true;
                if key.section != section {
                    problems.push(
                        Some(k.span()),
                        format!(
                            "`{}` belongs in {}, not {}",
                            key.name,
                            key.section.table(),
                            section.table()
                        ),
                    );
                    continue;
                }
                if matches!(v.get_ref(), toml::Value::Array(_) | toml::Value::Table(_)) {
                    problems.push(
                        Some(v.span()),
                        format!(
                            "`{}` in {} takes one value ({}); to sweep it, make it an axis in [grid]",
                            key.name,
                            section.table(),
                            allowed(key)
                        ),
                    );
                    continue;
                }
                match scalar(key, v.get_ref()) {
                    Ok(value) => {
                        base[i] = value;
                        origin[i] = Origin::Fixed;
                        spans[i] = Some(k.span());
                    }
                    Err(msg) => problems.push(Some(v.span()), msg),
                }
            }
        }

        // Axes, in file order.
        let mut axes: Vec<(usize, Axis)> = Vec::new();
        if let Some(grid) = &wire.grid {
            for (k, v) in grid {
                let Some(i) = keys::index(k.get_ref()) else {
                    problems.push(
                        Some(k.span()),
                        format!(
                            "unknown key `{}` in [grid]{}",
                            k.get_ref(),
                            unknown_key_hint(
                                k.get_ref(),
                                &mut mentioned,
                                &KEYS.iter().map(|key| key.name).collect::<Vec<_>>()
                            )
                        ),
                    );
                    continue;
                };
                let key = &KEYS[i];
                mentioned[i] = true;
                if origin[i] == Origin::Fixed {
                    let (line, _) = spans[i].as_ref().map_or((0, 0), |s| lines.at(s.start));
                    problems.push(
                        Some(k.span()),
                        format!(
                            "`{}` is fixed in {} (line {line}) and also a grid axis; a key is either fixed or an axis",
                            key.name,
                            key.section.table()
                        ),
                    );
                    continue;
                }
                match axis_values(key, v.get_ref()) {
                    Ok(values) => {
                        origin[i] = Origin::Axis;
                        spans[i] = Some(k.span());
                        axes.push((k.span().start, Axis { key: i, values }));
                    }
                    Err(msg) => problems.push(Some(v.span()), msg),
                }
            }
        }
        axes.sort_by_key(|(start, _)| *start);
        let axes: Vec<Axis> = axes.into_iter().map(|(_, a)| a).collect();

        // Sampled parameters (design of experiments).
        let sample = wire.sample.as_ref().and_then(|table| {
            for k in table.get_ref().keys() {
                if let Some(i) = keys::index(k.get_ref()) {
                    mentioned[i] = true;
                }
            }
            match crate::sweep::sample::parse(table.get_ref(), Some(table.span())) {
                Err(list) => {
                    for (span, msg) in list {
                        problems.push(span, msg);
                    }
                    None
                }
                Ok((sample, keys_at)) => {
                    let mut ok = true;
                    for (i, span) in keys_at {
                        if origin[i] != Origin::Default {
                            ok = false;
                            let (line, _) =
                                spans[i].as_ref().map_or((0, 0), |s| lines.at(s.start));
                            let place = if origin[i] == Origin::Axis {
                                "a grid axis".to_string()
                            } else {
                                format!("fixed in {}", KEYS[i].section.table())
                            };
                            problems.push(
                                Some(span),
                                format!(
                                    "`{}` is {place} (line {line}) and also sampled in [sample]; a key is fixed, an axis or sampled",
                                    KEYS[i].name
                                ),
                            );
                        } else {
                            origin[i] = Origin::Sampled;
                            spans[i] = Some(span);
                        }
                    }
                    ok.then_some(sample)
                }
            }
        });

        let speed = keys::index("speed_rpm").unwrap_or_default();
        if !mentioned[speed] {
            problems.push(
                None,
                "`speed_rpm` has no default: set it in [model] or make it an axis in [grid]".into(),
            );
        }

        // Method-specific settings.
        let method_i = keys::index("method").unwrap_or_default();
        if origin[method_i] != Origin::Axis {
            let method = base[method_i].clone();
            for (setting, applies) in [("step_s", "rk4"), ("rtol", "adaptive")] {
                let i = keys::index(setting).unwrap_or_default();
                if origin[i] != Origin::Default && method != Value::Choice(applies) {
                    problems.push(
                        spans[i].clone(),
                        format!(
                            "`{setting}` applies only to method = \"{applies}\", but method is {method}"
                        ),
                    );
                }
            }
        }

        // Settings that need another: the housing's keys need a pedestal,
        // the housing signal too, the sensor's damping a resonance.
        let fixed = |name: &str| {
            let i = keys::index(name).unwrap_or_default();
            (origin[i] != Origin::Axis && origin[i] != Origin::Sampled).then(|| base[i].clone())
        };
        let given = |name: &str| {
            let i = keys::index(name).unwrap_or_default();
            (origin[i] != Origin::Default).then(|| spans[i].clone())
        };
        if fixed("housing") == Some(Value::Choice("rigid")) {
            for name in keys::HOUSING_KEYS {
                if let Some(span) = given(name) {
                    problems.push(
                        span,
                        format!(
                            "`{name}` applies only to housing = \"pedestal\", but housing is \"rigid\" \
                             (set `housing = \"pedestal\"` in [model], or remove `{name}`)"
                        ),
                    );
                }
            }
            if fixed("signal") == Some(Value::Choice("housing")) {
                let span = given("signal").flatten();
                problems.push(
                    span,
                    "`signal = \"housing\"` needs `housing = \"pedestal\"`: a rigid housing \
                     does not move (set `housing = \"pedestal\"` in [model])"
                        .into(),
                );
            }
        }
        if fixed("sensor_resonance_hz") == Some(Value::Real(0.0))
            && let Some(span) = given("sensor_damping_ratio")
        {
            problems.push(
                span,
                "`sensor_damping_ratio` applies only with a sensor resonance, but \
                 `sensor_resonance_hz` is 0 (none): set `sensor_resonance_hz` > 0, or remove \
                 `sensor_damping_ratio`"
                    .into(),
            );
        }

        let output = match wire.output {
            None => OutputSettings {
                spectra: false,
                spectra_max_hz: None,
                waveforms: false,
                poincare: false,
            },
            Some(out) => {
                let spectra = out.spectra.unwrap_or(false);
                if let Some(max) = &out.spectra_max_hz {
                    let x = *max.get_ref();
                    if !spectra {
                        problems.push(
                            Some(max.span()),
                            "`spectra_max_hz` has no effect without `spectra = true` in [output]"
                                .into(),
                        );
                    } else if !(x.is_finite() && x > 0.0) {
                        problems.push(
                            Some(max.span()),
                            format!("`spectra_max_hz` must be a number of Hz > 0, not {x}"),
                        );
                    }
                }
                OutputSettings {
                    spectra,
                    spectra_max_hz: out.spectra_max_hz.map(|s| s.into_inner()),
                    waveforms: out.waveforms.unwrap_or(false),
                    poincare: out.poincare.unwrap_or(false),
                }
            }
        };

        let mut case_count: usize = 1;
        for axis in &axes {
            case_count = case_count.saturating_mul(axis.values.len());
        }
        if let Some(sample) = &sample {
            case_count = case_count.saturating_mul(sample.n);
        }
        if case_count > MAX_CASES {
            // The exact count (u128 holds any product of the axis limits).
            let mut exact: u128 = 1;
            let mut dims: Vec<String> = Vec::new();
            for a in &axes {
                exact = exact.saturating_mul(a.values.len() as u128);
                dims.push(format!("{} ({})", KEYS[a.key].name, a.values.len()));
            }
            if let Some(sample) = &sample {
                exact = exact.saturating_mul(sample.n as u128);
                dims.push(format!(
                    "a {} sample ({})",
                    sample.method.as_str(),
                    sample.n
                ));
            }
            problems.push(
                None,
                format!(
                    "the sweep has {exact} cases ({}), at most {MAX_CASES} allowed: shorten an axis \
                     or the sample's n, or split the sweep into several files",
                    dims.join(" × ")
                ),
            );
        }

        if !problems.list.is_empty() {
            let mut list = problems.list;
            list.sort_by_key(|(order, _)| *order);
            return Err(fail(list.into_iter().map(|(_, p)| p).collect()));
        }

        let sweep = Sweep {
            name,
            description: wire.description.unwrap_or_default(),
            file: file.to_string(),
            sha256: sha256_hex(text.as_bytes()),
            base,
            origin,
            axes,
            sample,
            output,
            case_count,
            memory: CaseMemory::default(),
            work: CaseWork::default(),
            cases_hash: std::sync::OnceLock::new(),
            spans,
            text_lines: lines.clone(),
        };
        let Some(progress) = progress else {
            return Ok(sweep);
        };

        // Every case's physics, before anything runs, in parallel chunks
        // (a 10⁷-case sweep validates in seconds, not minutes). A problem
        // that does not depend on the axes would repeat in every case: each
        // distinct problem is reported once, with its first case and a
        // count. Chunks are merged in case order, so the report is the
        // same on any number of threads.
        let mut sweep = sweep;
        let total = sweep.case_count;
        let done = AtomicUsize::new(0);
        let started = Instant::now();
        let last_report = Mutex::new(None::<Instant>);
        let every = progress_after();
        let checks: Vec<ChunkCheck> = (0..total.div_ceil(VALIDATION_CHUNK))
            .into_par_iter()
            .map(|chunk| {
                let ids = chunk * VALIDATION_CHUNK..((chunk + 1) * VALIDATION_CHUNK).min(total);
                let check = sweep.check_cases(ids.clone());
                let done = done.fetch_add(ids.len(), Ordering::Relaxed) + ids.len();
                if started.elapsed() >= every
                    && let Ok(mut last) = last_report.try_lock()
                    && last.is_none_or(|t| t.elapsed() >= every)
                {
                    *last = Some(Instant::now());
                    progress(&Validation {
                        done,
                        total,
                        elapsed: started.elapsed(),
                    });
                }
                check
            })
            .collect();
        let mut distinct: Vec<(CaseProblem, usize)> = Vec::new();
        let mut failed_cases = 0usize;
        for check in checks {
            failed_cases += check.failed;
            sweep.memory.workspace_bytes = sweep
                .memory
                .workspace_bytes
                .max(check.memory.workspace_bytes);
            sweep.memory.result_bytes = sweep.memory.result_bytes.max(check.memory.result_bytes);
            sweep.work.total += check.work.total;
            sweep.work.largest = sweep.work.largest.max(check.work.largest);
            for (p, n) in check.distinct {
                add_distinct(&mut distinct, p, n, MAX_CASE_PROBLEMS);
            }
        }
        if started.elapsed() >= every {
            progress(&Validation {
                done: total,
                total,
                elapsed: started.elapsed(),
            });
        }
        if failed_cases > 0 {
            let mut shown = 0;
            let mut list: Vec<Problem> = distinct
                .into_iter()
                .map(|(p, n)| {
                    shown += n;
                    let more = match n {
                        1 => String::new(),
                        2 => " (and 1 more case)".to_string(),
                        n => format!(" (and {} more cases)", n - 1),
                    };
                    Problem {
                        at: p.span.map(|s| lines.at(s.start)),
                        message: format!("{}: {}{more}", p.case, p.detail),
                    }
                })
                .collect();
            if failed_cases > shown {
                // The count of the cases not listed goes with the last
                // listed problem, so that every problem keeps its place.
                let more = format!(
                    "; ... and {} more invalid cases ({failed_cases} of {} in all)",
                    failed_cases - shown,
                    sweep.case_count
                );
                if let Some(last) = list.last_mut() {
                    last.message.push_str(&more);
                }
            }
            return Err(fail(list));
        }
        Ok(sweep)
    }
}
