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
use crate::sweep::sample::Sample;
use crate::sweep::wire::{
    FileKind, LineIndex, WireOutput, WireSweep, WireTable, allowed, axis_values,
    explain_toml_error, scalar,
};
use crate::sweep::{
    Axis, CaseMemory, CaseProblem, CaseTable, CaseWork, FileError, MAX_CASES, Origin,
    OutputSettings, PROGRESS_AFTER, Problem, Sweep, Validation,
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

/// A `[cases]` table, read from the file or given in memory, with the
/// text a run records when it is not the file's.
struct TableGiven {
    table: crate::sweep::CaseTable,
    recorded_text: Option<String>,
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

    /// The problems in file order (those without a place last, in the
    /// order they were found).
    pub(crate) fn into_sorted(self) -> Vec<Problem> {
        let mut list = self.list;
        list.sort_by_key(|(order, _)| *order);
        list.into_iter().map(|(_, p)| p).collect()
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
    /// Parses and validates the sweep file `text`, named `file` in messages
    /// (a `[cases] file` is found in `file`'s folder).
    pub fn parse(file: &str, text: &str) -> crate::error::Result<Sweep> {
        Sweep::parse_with_progress(file, text, &|_| {})
    }

    /// Parses `text` like [`Sweep::parse`]`(file, text)`, with `table` as
    /// its `[cases]` (the text must not have a `[cases]` section of its
    /// own: an error if it does). The table's rows enter the sweep's
    /// identity ([`Sweep::sha256`], [`Sweep::cases_sha256`]) as a
    /// `[cases] file`'s do, and a run records them
    /// ([`Sweep::text_to_record`]).
    pub fn parse_with_cases(
        file: &str,
        text: &str,
        table: CaseTable,
    ) -> crate::error::Result<Sweep> {
        let wire = read_wire(file, text)?;
        if let Some(cases) = &wire.cases {
            let lines = LineIndex::new(text);
            return Err(FileError {
                kind: FileKind::Sweep,
                file: file.to_string(),
                problems: vec![Problem {
                    at: Some(lines.at(cases.span().start)),
                    message: format!(
                        "the sweep has a [cases] section of its own, and {} is given as its \
                         cases: remove the [cases] section (or give no table)",
                        table.source()
                    ),
                }],
            }
            .into());
        }
        let recorded = crate::sweep::cases::record_memory_rows(text, &table);
        let cases = TableGiven {
            table,
            recorded_text: Some(recorded),
        };
        Ok(Sweep::structure_from_wire(file, text, wire, Some(cases))?.validate_cases(&|_| {})?)
    }

    /// [`Sweep::parse`], calling `progress` about once a second while the
    /// cases are validated (first after [`PROGRESS_AFTER`]; never for a
    /// sweep that validates sooner), and once more at the end.
    pub fn parse_with_progress(
        file: &str,
        text: &str,
        progress: &(dyn Fn(&Validation) + Sync),
    ) -> crate::error::Result<Sweep> {
        Ok(
            Sweep::structure_from_wire(file, text, read_wire(file, text)?, None)?
                .validate_cases(progress)?,
        )
    }

    /// The sweep file `text` checked key by key, without validating its
    /// cases' physics: for comparing what two sweeps' cases are
    /// ([`crate::sweep::compare`]), where a 10⁷-case validation would cost
    /// a minute and say nothing new.
    pub(crate) fn parse_structure(file: &str, text: &str) -> Result<Sweep, FileError> {
        Sweep::structure_from_wire(file, text, read_wire(file, text)?, None)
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
        let wire = WireSweep {
            name,
            description,
            model,
            grid: None,
            sample: None,
            cases: None,
            solver,
            output: None,
        };
        Sweep::structure_from_wire(file, text, wire, None)?.validate_cases(&|_| {})
    }

    /// The wire sweep checked section by section into a [`Sweep`] whose
    /// cases are not validated yet (its memory and work are zero): every
    /// problem of its keys, in file order, or the sweep. `given`: a table
    /// given in memory as its `[cases]`.
    fn structure_from_wire(
        file: &str,
        text: &str,
        wire: WireSweep,
        given: Option<TableGiven>,
    ) -> Result<Sweep, FileError> {
        let lines = LineIndex::new(text);
        let mut checks = KeyChecks::new(&lines);
        checks.check_name(&wire.name);
        for (section, table) in [
            (Section::Model, &wire.model),
            (Section::Solver, &wire.solver),
        ] {
            if let Some(table) = table {
                checks.check_fixed_table(section, table);
            }
        }
        let axes = wire
            .grid
            .as_ref()
            .map_or_else(Vec::new, |grid| checks.check_grid(grid));
        let sample = wire
            .sample
            .as_ref()
            .and_then(|table| checks.check_sample(table));
        let cases = match (&wire.cases, given) {
            (_, Some(given)) => Some(given),
            (Some(section), None) => checks.read_cases(file, text, section),
            (None, None) => None,
        };
        let cases = cases.and_then(|c| {
            let place = wire.cases.as_ref().map(Spanned::span);
            checks
                .check_cases(&c.table, wire.sample.as_ref(), place)
                .then_some(c)
        });
        checks.check_speed_is_given();
        checks.check_method_settings();
        checks.check_settings_that_need_another();
        let output = output_settings(wire.output, &mut checks.problems);
        let rows = cases.as_ref().map(|c| c.table.rows());
        let case_count = count_cases(&axes, sample.as_ref(), rows);
        if case_count > MAX_CASES {
            checks
                .problems
                .push(None, too_many_cases(&axes, sample.as_ref(), rows));
        }
        if !checks.problems.list.is_empty() {
            return Err(FileError {
                kind: FileKind::Sweep,
                file: file.to_string(),
                problems: checks.problems.into_sorted(),
            });
        }
        let KeyChecks {
            base,
            origin,
            spans,
            ..
        } = checks;
        let (table, recorded_text) = match cases {
            Some(c) => (Some(std::sync::Arc::new(c.table)), c.recorded_text),
            None => (None, None),
        };
        let recorded = recorded_text.as_deref().unwrap_or(text);
        Ok(Sweep {
            name: wire.name.into_inner(),
            description: wire.description.unwrap_or_default(),
            file: file.to_string(),
            sha256: sha256_hex(recorded.as_bytes()),
            base,
            origin,
            axes,
            sample,
            table,
            recorded_text,
            output,
            case_count,
            memory: CaseMemory::default(),
            work: CaseWork::default(),
            cases_hash: std::sync::OnceLock::new(),
            spans,
            text_lines: lines,
        })
    }

    /// Every case's physics, before anything runs, in parallel chunks (a
    /// 10⁷-case sweep validates in seconds, not minutes): the sweep with
    /// the memory and work its cases need, or its cases' problems. A
    /// problem that does not depend on the axes would repeat in every
    /// case: each distinct problem is reported once, with its first case
    /// and a count. Chunks are merged in case order, so the report is the
    /// same on any number of threads.
    fn validate_cases(
        mut self,
        progress: &(dyn Fn(&Validation) + Sync),
    ) -> Result<Sweep, FileError> {
        let total = self.case_count;
        let started = Instant::now();
        let every = progress_after();
        let checks = self.check_chunks(progress, started, every);
        let (distinct, failed_cases) = self.add_up(checks);
        if started.elapsed() >= every {
            progress(&Validation {
                done: total,
                total,
                elapsed: started.elapsed(),
            });
        }
        if failed_cases == 0 {
            return Ok(self);
        }
        Err(FileError {
            kind: FileKind::Sweep,
            file: self.file.clone(),
            problems: self.case_problems(distinct, failed_cases),
        })
    }

    /// Every chunk of cases validated on the rayon pool, in case order,
    /// calling `progress` at most once per `every` once `every` has passed
    /// since `started`.
    fn check_chunks(
        &self,
        progress: &(dyn Fn(&Validation) + Sync),
        started: Instant,
        every: Duration,
    ) -> Vec<ChunkCheck> {
        let total = self.case_count;
        let done = AtomicUsize::new(0);
        let last_report = Mutex::new(None::<Instant>);
        (0..total.div_ceil(VALIDATION_CHUNK))
            .into_par_iter()
            .map(|chunk| {
                let ids = chunk * VALIDATION_CHUNK..((chunk + 1) * VALIDATION_CHUNK).min(total);
                let check = self.check_cases(ids.clone());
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
            .collect()
    }

    /// The chunks' findings added up, in case order: the memory and work
    /// into the sweep; the distinct problems (at most
    /// [`MAX_CASE_PROBLEMS`], with counts) and the number of failed cases
    /// returned.
    fn add_up(&mut self, checks: Vec<ChunkCheck>) -> (Vec<(CaseProblem, usize)>, usize) {
        let mut distinct: Vec<(CaseProblem, usize)> = Vec::new();
        let mut failed_cases = 0usize;
        for check in checks {
            failed_cases += check.failed;
            self.memory.workspace_bytes = self
                .memory
                .workspace_bytes
                .max(check.memory.workspace_bytes);
            self.memory.result_bytes = self.memory.result_bytes.max(check.memory.result_bytes);
            self.work.total += check.work.total;
            self.work.largest = self.work.largest.max(check.work.largest);
            for (p, n) in check.distinct {
                add_distinct(&mut distinct, p, n, MAX_CASE_PROBLEMS);
            }
        }
        (distinct, failed_cases)
    }

    /// The distinct case problems as the file's problems, each with its
    /// count of further cases; the cases not listed are counted on the
    /// last one.
    fn case_problems(
        &self,
        distinct: Vec<(CaseProblem, usize)>,
        failed_cases: usize,
    ) -> Vec<Problem> {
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
                    at: p.span.map(|s| self.text_lines.at(s.start)),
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
                self.case_count
            );
            if let Some(last) = list.last_mut() {
                last.message.push_str(&more);
            }
        }
        list
    }
}

/// What the key-by-key checks of a sweep file's sections build up: every
/// key's value, where it comes from and where the file sets it, the keys
/// the file mentions (valid or not, so that a misspelt key causes no
/// follow-on "missing" error), and the problems found.
struct KeyChecks<'a> {
    lines: &'a LineIndex,
    problems: Problems<'a>,
    base: Vec<Value>,
    origin: Vec<Origin>,
    spans: Vec<Option<Range<usize>>>,
    mentioned: Vec<bool>,
}

impl<'a> KeyChecks<'a> {
    /// Every key at its default, nothing mentioned, no problem.
    fn new(lines: &'a LineIndex) -> KeyChecks<'a> {
        KeyChecks {
            lines,
            problems: Problems::new(lines),
            base: keys::defaults(),
            origin: vec![Origin::Default; KEYS.len()],
            spans: vec![None; KEYS.len()],
            mentioned: vec![false; KEYS.len()],
        }
    }

    /// The line where key `i` is set (0 when it is not).
    fn line_where_set(&self, i: usize) -> usize {
        self.spans[i]
            .as_ref()
            .map_or((0, 0), |s| self.lines.at(s.start))
            .0
    }

    /// `name`: a folder name, not longer than [`MAX_NAME_LEN`].
    fn check_name(&mut self, wire_name: &Spanned<String>) {
        let name = wire_name.get_ref();
        let name_ok = !name.is_empty()
            && !name.starts_with('.')
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !name_ok {
            self.problems.push(
                Some(wire_name.span()),
                format!(
                    "`name` = \"{name}\" must be a folder name: letters, digits, '-', '_' and '.', not starting with '.'"
                ),
            );
        } else if name.len() > MAX_NAME_LEN {
            self.problems.push(
                Some(wire_name.span()),
                format!(
                    "`name` is {} characters long, at most {MAX_NAME_LEN} allowed: it becomes the \
                     folder results/<name> (file systems refuse longer names); shorten it",
                    name.len()
                ),
            );
        }
    }

    /// `[model]` or `[solver]` (`section`): fixed values.
    fn check_fixed_table(&mut self, section: Section, table: &WireTable) {
        for (k, v) in table {
            self.check_fixed_key(section, k, v);
        }
    }

    /// One key `k` = `v` of `[model]` or `[solver]`: a known key of that
    /// section with one valid value, which is then fixed.
    fn check_fixed_key(&mut self, section: Section, k: &Spanned<String>, v: &Spanned<toml::Value>) {
        let Some(i) = keys::index(k.get_ref()) else {
            let same: Vec<&str> = KEYS
                .iter()
                .filter(|key| key.section == section)
                .map(|key| key.name)
                .collect();
            let hint = unknown_key_hint(k.get_ref(), &mut self.mentioned, &same);
            self.problems.push(
                Some(k.span()),
                format!("unknown key `{}` in {}{hint}", k.get_ref(), section.table()),
            );
            return;
        };
        let key = &KEYS[i];
        self.mentioned[i] = true;
        if key.section != section {
            self.problems.push(
                Some(k.span()),
                format!(
                    "`{}` belongs in {}, not {}",
                    key.name,
                    key.section.table(),
                    section.table()
                ),
            );
            return;
        }
        if matches!(v.get_ref(), toml::Value::Array(_) | toml::Value::Table(_)) {
            self.problems.push(
                Some(v.span()),
                format!(
                    "`{}` in {} takes one value ({}); to sweep it, make it an axis in [grid]",
                    key.name,
                    section.table(),
                    allowed(key)
                ),
            );
            return;
        }
        match scalar(key, v.get_ref()) {
            Ok(value) => {
                self.base[i] = value;
                self.origin[i] = Origin::Fixed;
                self.spans[i] = Some(k.span());
            }
            Err(msg) => self.problems.push(Some(v.span()), msg),
        }
    }

    /// `[grid]`: the valid axes, in file order.
    fn check_grid(&mut self, grid: &WireTable) -> Vec<Axis> {
        let mut axes: Vec<(usize, Axis)> = Vec::new();
        for (k, v) in grid {
            if let Some(axis) = self.check_axis(k, v) {
                axes.push((k.span().start, axis));
            }
        }
        axes.sort_by_key(|(start, _)| *start);
        axes.into_iter().map(|(_, a)| a).collect()
    }

    /// One axis `k` = `v` of `[grid]`: a known key, not fixed, with valid
    /// values (None: a problem, recorded).
    fn check_axis(&mut self, k: &Spanned<String>, v: &Spanned<toml::Value>) -> Option<Axis> {
        let Some(i) = keys::index(k.get_ref()) else {
            let every: Vec<&str> = KEYS.iter().map(|key| key.name).collect();
            let hint = unknown_key_hint(k.get_ref(), &mut self.mentioned, &every);
            self.problems.push(
                Some(k.span()),
                format!("unknown key `{}` in [grid]{hint}", k.get_ref()),
            );
            return None;
        };
        let key = &KEYS[i];
        self.mentioned[i] = true;
        if self.origin[i] == Origin::Fixed {
            let line = self.line_where_set(i);
            self.problems.push(
                Some(k.span()),
                format!(
                    "`{}` is fixed in {} (line {line}) and also a grid axis; a key is either fixed or an axis",
                    key.name,
                    key.section.table()
                ),
            );
            return None;
        }
        match axis_values(key, v.get_ref()) {
            Ok(values) => {
                self.origin[i] = Origin::Axis;
                self.spans[i] = Some(k.span());
                Some(Axis { key: i, values })
            }
            Err(msg) => {
                self.problems.push(Some(v.span()), msg);
                None
            }
        }
    }

    /// `[sample]` (design of experiments): its design, when it is valid
    /// and samples no key that is fixed or an axis.
    fn check_sample(&mut self, table: &Spanned<WireTable>) -> Option<Sample> {
        for k in table.get_ref().keys() {
            if let Some(i) = keys::index(k.get_ref()) {
                self.mentioned[i] = true;
            }
        }
        match crate::sweep::sample::parse(table.get_ref(), Some(table.span())) {
            Err(list) => {
                for (span, msg) in list {
                    self.problems.push(span, msg);
                }
                None
            }
            Ok((sample, keys_at)) => self.claim_sampled_keys(keys_at).then_some(sample),
        }
    }

    /// Marks the keys a sample varies (each with the span of its name) as
    /// sampled; false when one of them is already fixed or an axis.
    fn claim_sampled_keys(&mut self, keys_at: Vec<(usize, Range<usize>)>) -> bool {
        let mut ok = true;
        for (i, span) in keys_at {
            if self.origin[i] != Origin::Default {
                ok = false;
                let line = self.line_where_set(i);
                let place = if self.origin[i] == Origin::Axis {
                    "a grid axis".to_string()
                } else {
                    format!("fixed in {}", KEYS[i].section.table())
                };
                self.problems.push(
                    Some(span),
                    format!(
                        "`{}` is {place} (line {line}) and also sampled in [sample]; a key is fixed, an axis or sampled",
                        KEYS[i].name
                    ),
                );
            } else {
                self.origin[i] = Origin::Sampled;
                self.spans[i] = Some(span);
            }
        }
        ok
    }

    /// `[cases]` of the sweep file `file` (its `text`) read into its table
    /// (None: a problem, recorded).
    fn read_cases(
        &mut self,
        file: &str,
        text: &str,
        section: &Spanned<crate::sweep::wire::WireCases>,
    ) -> Option<TableGiven> {
        match crate::sweep::cases::read_section(file, text, section) {
            Ok(read) => Some(TableGiven {
                table: read.table,
                recorded_text: read.recorded_text,
            }),
            Err(list) => {
                // Keys the table names are mentioned (no follow-on
                // "missing speed_rpm").
                self.mentioned[keys::index("speed_rpm").unwrap_or_default()] = true;
                for (span, msg) in list {
                    self.problems.push(span, msg);
                }
                None
            }
        }
    }

    /// Marks the columns of `table` (placed at `place`: the `[cases]`
    /// section, None for a table in memory) as its keys; false when the
    /// sweep also has a `[sample]`, or a column is already fixed or an
    /// axis (each problem named with both places).
    fn check_cases(
        &mut self,
        table: &crate::sweep::CaseTable,
        sample: Option<&Spanned<WireTable>>,
        place: Option<Range<usize>>,
    ) -> bool {
        if let Some(sample_table) = sample {
            let line = self.lines.at(sample_table.span().start).0;
            self.problems.push(
                place.clone().or(Some(sample_table.span())),
                format!(
                    "the sweep has both [sample] (line {line}) and {}: its cases come from \
                     one of them; remove [sample] or [cases]",
                    match table.source() {
                        "[cases]" => "[cases]".to_string(),
                        other => format!("[cases] ({other})"),
                    }
                ),
            );
            for &k in table.columns() {
                self.mentioned[k] = true;
            }
            return false;
        }
        let mut ok = true;
        for (c, &i) in table.columns().iter().enumerate() {
            self.mentioned[i] = true;
            let at = table.column_span(c).or_else(|| place.clone());
            if self.origin[i] != Origin::Default {
                ok = false;
                let line = self.line_where_set(i);
                let there = if self.origin[i] == Origin::Axis {
                    "a [grid] axis".to_string()
                } else {
                    format!("fixed in {}", KEYS[i].section.table())
                };
                self.problems.push(
                    at.or_else(|| self.spans[i].clone()),
                    format!(
                        "`{}` is a column of {} and also {there} (line {line}); a key is fixed, an axis or a column of [cases]: remove one",
                        KEYS[i].name,
                        table.source()
                    ),
                );
            } else {
                self.origin[i] = Origin::Cases;
                self.spans[i] = at;
            }
        }
        ok
    }

    /// `speed_rpm`, which has no default, is written somewhere.
    fn check_speed_is_given(&mut self) {
        let speed = keys::index("speed_rpm").unwrap_or_default();
        if !self.mentioned[speed] {
            self.problems.push(
                None,
                "`speed_rpm` has no default: set it in [model] or make it an axis in [grid]".into(),
            );
        }
    }

    /// `step_s` and `rtol` only with the method they apply to (when the
    /// method is not an axis).
    fn check_method_settings(&mut self) {
        let method_i = keys::index("method").unwrap_or_default();
        if matches!(self.origin[method_i], Origin::Axis | Origin::Cases) {
            return;
        }
        let method = self.base[method_i].clone();
        for (setting, applies) in [("step_s", "rk4"), ("rtol", "adaptive")] {
            let i = keys::index(setting).unwrap_or_default();
            if self.origin[i] != Origin::Default && method != Value::Choice(applies) {
                self.problems.push(
                    self.spans[i].clone(),
                    format!(
                        "`{setting}` applies only to method = \"{applies}\", but method is {method}"
                    ),
                );
            }
        }
    }

    /// Key `name`'s value when it is the same in every case (default or
    /// fixed).
    fn same_in_every_case(&self, name: &str) -> Option<Value> {
        let i = keys::index(name).unwrap_or_default();
        matches!(self.origin[i], Origin::Default | Origin::Fixed).then(|| self.base[i].clone())
    }

    /// Where key `name` is given (Some(None): given without a place), None
    /// for a default.
    fn given(&self, name: &str) -> Option<Option<Range<usize>>> {
        let i = keys::index(name).unwrap_or_default();
        (self.origin[i] != Origin::Default).then(|| self.spans[i].clone())
    }

    /// Settings that need another: the housing's keys need a pedestal, the
    /// housing signal too, the sensor's damping a resonance.
    fn check_settings_that_need_another(&mut self) {
        if self.same_in_every_case("housing") == Some(Value::Choice("rigid")) {
            for name in keys::HOUSING_KEYS {
                if let Some(span) = self.given(name) {
                    self.problems.push(
                        span,
                        format!(
                            "`{name}` applies only to housing = \"pedestal\", but housing is \"rigid\" \
                             (set `housing = \"pedestal\"` in [model], or remove `{name}`)"
                        ),
                    );
                }
            }
            if self.same_in_every_case("signal") == Some(Value::Choice("housing")) {
                let span = self.given("signal").flatten();
                self.problems.push(
                    span,
                    "`signal = \"housing\"` needs `housing = \"pedestal\"`: a rigid housing \
                     does not move (set `housing = \"pedestal\"` in [model])"
                        .into(),
                );
            }
        }
        if self.same_in_every_case("sensor_resonance_hz") == Some(Value::Real(0.0))
            && let Some(span) = self.given("sensor_damping_ratio")
        {
            self.problems.push(
                span,
                "`sensor_damping_ratio` applies only with a sensor resonance, but \
                 `sensor_resonance_hz` is 0 (none): set `sensor_resonance_hz` > 0, or remove \
                 `sensor_damping_ratio`"
                    .into(),
            );
        }
    }
}

/// `[output]`'s settings (all off without it); `spectra_max_hz` only with
/// spectra, and a number of Hz > 0.
fn output_settings(wire: Option<WireOutput>, problems: &mut Problems<'_>) -> OutputSettings {
    let Some(out) = wire else {
        return OutputSettings {
            spectra: false,
            spectra_max_hz: None,
            waveforms: false,
            poincare: false,
        };
    };
    let spectra = out.spectra.unwrap_or(false);
    if let Some(max) = &out.spectra_max_hz {
        let x = *max.get_ref();
        if !spectra {
            problems.push(
                Some(max.span()),
                "`spectra_max_hz` has no effect without `spectra = true` in [output]".into(),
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

/// The number of cases: the product of the axis lengths, times the
/// sample's points or the table's rows (saturating).
fn count_cases(axes: &[Axis], sample: Option<&Sample>, rows: Option<usize>) -> usize {
    let mut case_count: usize = 1;
    for axis in axes {
        case_count = case_count.saturating_mul(axis.values.len());
    }
    if let Some(sample) = sample {
        case_count = case_count.saturating_mul(sample.n);
    }
    if let Some(rows) = rows {
        case_count = case_count.saturating_mul(rows);
    }
    case_count
}

/// The problem of a sweep with more than [`MAX_CASES`] cases: the exact
/// count and its factors.
fn too_many_cases(axes: &[Axis], sample: Option<&Sample>, rows: Option<usize>) -> String {
    // The exact count (u128 holds any product of the axis limits).
    let mut exact: u128 = 1;
    let mut dims: Vec<String> = Vec::new();
    for a in axes {
        exact = exact.saturating_mul(a.values.len() as u128);
        dims.push(format!("{} ({})", KEYS[a.key].name, a.values.len()));
    }
    if let Some(sample) = sample {
        exact = exact.saturating_mul(sample.n as u128);
        dims.push(format!(
            "a {} sample ({})",
            sample.method.as_str(),
            sample.n
        ));
    }
    if let Some(rows) = rows {
        exact = exact.saturating_mul(rows as u128);
        dims.push(format!("[cases] ({rows} rows)"));
    }
    format!(
        "the sweep has {exact} cases ({}), at most {MAX_CASES} allowed: shorten an axis \
         or the sample's n, or split the sweep into several files",
        dims.join(" × ")
    )
}
