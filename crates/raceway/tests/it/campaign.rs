//! Issue 23's campaign: runs, merges and readers raced on one results folder
//! and stopped at random points (SIGKILL, SIGINT, SIGTERM), a few hundred
//! seeded trials of the real binary. After every trial:
//!
//! - (a) each folder written is either complete (its manifest says so) and
//!   equal to a clean run (`raceway diff REF DIR` exits 0 and the values of
//!   cases.parquet and spectra.parquet are the clean run's), or clearly
//!   incomplete: `diff` and `plot` refuse it (nonzero exit, a message) and
//!   the plain command again (`raceway run SWEEP --out DIR`, or the same
//!   merge) completes it equal to the clean run; a reader racing the
//!   writers never reports a difference (`diff` exit 1);
//! - (b) no file raceway did not write is touched: the sweep file and
//!   sentinels beside the folders (their bytes and mtimes), a user's file in
//!   a raceway folder, the reference and the merged shards (whole trees),
//!   the parent folder's entries (nothing new appears there), and a user's
//!   folder given as `--out` (refused, left byte-identical);
//! - (c) every exit status is a documented one: 0, 1, 2, 130 after SIGINT,
//!   143 after SIGTERM, or death by the signal the test sent; a nonzero
//!   exit says why, and a writer's exit 2 is a documented refusal;
//! - (d) no process hangs (30 s each).
//!
//! `RACEWAY_CAMPAIGN_SEED=N` replays a campaign's schedule (the seed is
//! printed: the same scenarios, commands, start and kill times; where a
//! kill lands in a process still depends on the machine),
//! `RACEWAY_CAMPAIGN_TRIALS=N` sets the number of trials (default 240, cut
//! short after 120 s unless the count is given) and
//! `RACEWAY_CAMPAIGN_VERBOSE=1` prints every trial's processes.

use crate::common;

use std::collections::BTreeMap;
use std::fs::File;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

use arrow::array::RecordBatch;
use common::{Rng, bin};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

/// 32 short cases: a Saltelli design (N = 8, two parameters), so that
/// `raceway sensitivity` applies too; spectra on.
const SWEEP: &str = "name = \"camp\"\n[model]\ndefect_amplitude_um = 10\n\
[sample]\nmethod = \"saltelli\"\nn = 8\nspeed_rpm = { min = 600, max = 1200 }\n\
load_n = { min = 500, max = 1500 }\n\
[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.03\n\
sample_rate_hz = 5000\noversample = 4\n[output]\nspectra = true\nspectra_max_hz = 500\n";
const SWEEP_FILE: &str = "small.toml";
/// Cases per part: several parts per run, so kills land between commits.
const PART_CASES: &str = "8";
const TIMEOUT: Duration = Duration::from_secs(30);
const DEFAULT_TRIALS: usize = 240;
const DEFAULT_BUDGET: Duration = Duration::from_secs(120);

// ---------------------------------------------------------------- random

trait Draw {
    fn below(&mut self, n: u64) -> u64;
    fn chance(&mut self, p: f64) -> bool;
}

impl Draw for Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

// ---------------------------------------------------------------- processes

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sig {
    Kill,
    Int,
    Term,
}

impl Sig {
    fn name(self) -> &'static str {
        match self {
            Sig::Kill => "KILL",
            Sig::Int => "INT",
            Sig::Term => "TERM",
        }
    }
    fn number(self) -> i32 {
        match self {
            Sig::Kill => 9,
            Sig::Int => 2,
            Sig::Term => 15,
        }
    }
    fn draw(rng: &mut Rng) -> Sig {
        match rng.below(4) {
            0 | 1 => Sig::Kill,
            2 => Sig::Int,
            _ => Sig::Term,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Run,
    Merge,
    Reader,
}

/// A process of a trial: what, when it starts (ms from the trial's start),
/// and when after its start it is signalled.
#[derive(Clone, Debug)]
struct Spec {
    kind: Kind,
    args: Vec<String>,
    start_ms: u64,
    kill: Option<(u64, Sig)>,
}

impl Spec {
    fn line(&self) -> String {
        format!("raceway {}", self.args.join(" "))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum End {
    Code(i32),
    Signal(i32),
    Hung,
}

#[derive(Debug)]
struct Done {
    spec: Spec,
    end: End,
    /// The signal sent while it was running (None: not sent, or it had
    /// already exited).
    sent: Option<Sig>,
    stderr: String,
    secs: f64,
}

impl Done {
    fn describe(&self) -> String {
        let kill = match (self.spec.kill, self.sent) {
            (Some((ms, s)), Some(_)) => format!(", SIG{} at +{ms} ms", s.name()),
            (Some((ms, s)), None) => format!(", SIG{} at +{ms} ms (after it ended)", s.name()),
            (None, _) => String::new(),
        };
        let first = self
            .stderr
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        format!(
            "`{}` from {} ms{kill}: {:?} after {:.3} s; stderr: {}",
            self.spec.line(),
            self.spec.start_ms,
            self.end,
            self.secs,
            first.chars().take(300).collect::<String>()
        )
    }
}

struct Running {
    child: Child,
    started: Instant,
    sent: Option<Sig>,
    log: PathBuf,
}

fn signal_group(pid: u32, sig: Sig) {
    // The child leads its own process group (process_group(0)).
    let _ = Command::new("kill")
        .args(["-s", sig.name(), "--", &format!("-{pid}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
}

fn spawn(root: &Path, log: &Path, args: &[String]) -> Child {
    Command::new(bin())
        .args(args)
        .env("RACEWAY_PART_CASES", PART_CASES)
        .env_remove("RACEWAY_FAIL_COMMIT_AFTER")
        .current_dir(root)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(File::create(log).unwrap())
        .process_group(0)
        .spawn()
        .expect("starting raceway")
}

/// Runs the trial's processes on their schedule and waits for each (30 s
/// at most from its start).
fn execute(root: &Path, logs: &Path, specs: &[Spec]) -> Vec<Done> {
    // (time, index, is_kill): spawns before kills at the same time.
    let mut events: Vec<(u64, usize, bool)> = Vec::new();
    for (i, s) in specs.iter().enumerate() {
        events.push((s.start_ms, i, false));
        if let Some((after, _)) = s.kill {
            events.push((s.start_ms + after, i, true));
        }
    }
    events.sort_by_key(|&(t, i, k)| (t, k, i));
    let mut events = events.into_iter().peekable();
    let t0 = Instant::now();
    let mut running: Vec<Option<Running>> = specs.iter().map(|_| None).collect();
    let mut ends: Vec<Option<(End, f64)>> = specs.iter().map(|_| None).collect();
    // One loop: the events when they are due, and every process polled in
    // turn, so that each one's end is seen when it happens.
    while events.peek().is_some() || ends.iter().any(Option::is_none) {
        while let Some(&(at, i, is_kill)) = events.peek() {
            if t0.elapsed() < Duration::from_millis(at) {
                break;
            }
            events.next();
            if is_kill {
                let r = running[i].as_mut().unwrap();
                if ends[i].is_none() && r.child.try_wait().unwrap().is_none() {
                    let sig = specs[i].kill.unwrap().1;
                    signal_group(r.child.id(), sig);
                    r.sent = Some(sig);
                }
            } else {
                let log = logs.join(format!("{i}.stderr"));
                running[i] = Some(Running {
                    child: spawn(root, &log, &specs[i].args),
                    started: Instant::now(),
                    sent: None,
                    log,
                });
            }
        }
        for (r, end) in running.iter_mut().zip(ends.iter_mut()) {
            let Some(r) = r.as_mut() else { continue };
            if end.is_some() {
                continue;
            }
            if let Some(st) = r.child.try_wait().unwrap() {
                let e = match (st.code(), st.signal()) {
                    (Some(c), _) => End::Code(c),
                    (None, Some(s)) => End::Signal(s),
                    _ => End::Code(-1),
                };
                *end = Some((e, r.started.elapsed().as_secs_f64()));
            } else if r.started.elapsed() > TIMEOUT {
                signal_group(r.child.id(), Sig::Kill);
                let _ = r.child.wait();
                *end = Some((End::Hung, r.started.elapsed().as_secs_f64()));
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    running
        .into_iter()
        .zip(specs)
        .zip(ends)
        .map(|((r, spec), end)| {
            let r = r.unwrap();
            let (end, secs) = end.unwrap();
            Done {
                spec: spec.clone(),
                end,
                sent: r.sent,
                stderr: std::fs::read_to_string(&r.log).unwrap_or_default(),
                secs,
            }
        })
        .collect()
}

/// Runs one command to its end (no signal), 30 s at most.
fn once(root: &Path, logs: &Path, args: &[String]) -> Done {
    let spec = Spec {
        kind: Kind::Reader,
        args: args.to_vec(),
        start_ms: 0,
        kill: None,
    };
    execute(root, logs, &[spec]).pop().unwrap()
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

// ---------------------------------------------------------------- folders

/// Every file under `dir` (relative path → bytes and mtime) and every
/// folder (→ None): what "untouched" compares.
type Tree = BTreeMap<PathBuf, Option<(Vec<u8>, SystemTime)>>;

fn tree(dir: &Path) -> Tree {
    fn walk(base: &Path, dir: &Path, out: &mut Tree) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            let rel = p.strip_prefix(base).unwrap().to_path_buf();
            let meta = std::fs::symlink_metadata(&p).unwrap();
            if meta.is_dir() {
                out.insert(rel, None);
                walk(base, &p, out);
            } else {
                let bytes = std::fs::read(&p).unwrap_or_default();
                out.insert(rel, Some((bytes, meta.modified().unwrap())));
            }
        }
    }
    let mut t = Tree::new();
    walk(dir, dir, &mut t);
    t
}

fn tree_changes(before: &Tree, after: &Tree) -> Vec<String> {
    let mut v = Vec::new();
    for (p, b) in before {
        match after.get(p) {
            None => v.push(format!("{} removed", p.display())),
            Some(a) if a.as_ref().map(|x| &x.0) != b.as_ref().map(|x| &x.0) => {
                v.push(format!("{} rewritten", p.display()))
            }
            Some(a) if a.as_ref().map(|x| x.1) != b.as_ref().map(|x| x.1) => {
                v.push(format!("{} touched (mtime)", p.display()))
            }
            _ => {}
        }
    }
    for p in after.keys().filter(|p| !before.contains_key(*p)) {
        v.push(format!("{} created", p.display()));
    }
    v
}

fn read_parquet(path: &Path) -> Result<RecordBatch, String> {
    let f = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let schema = b.schema().clone();
    let mut batches = Vec::new();
    for batch in b.build().map_err(|e| format!("{}: {e}", path.display()))? {
        batches.push(batch.map_err(|e| format!("{}: {e}", path.display()))?);
    }
    arrow::compute::concat_batches(&schema, &batches).map_err(|e| e.to_string())
}

/// cases.parquet without wall_s, and spectra.parquet, both without file
/// metadata: the values a clean run must give.
fn values(dir: &Path) -> Result<(RecordBatch, RecordBatch), String> {
    let cases = read_parquet(&dir.join("cases.parquet"))?;
    let keep: Vec<usize> = (0..cases.num_columns())
        .filter(|&i| cases.schema().field(i).name() != "wall_s")
        .collect();
    let cases = cases.project(&keep).map_err(|e| e.to_string())?;
    let spectra = read_parquet(&dir.join("spectra.parquet"))?;
    Ok((
        common::without_file_metadata(cases),
        common::without_file_metadata(spectra),
    ))
}

fn manifest_state(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("manifest.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v["state"].as_str().map(String::from)
}

// ---------------------------------------------------------------- campaign

/// The references: a clean run, and the two clean shards (the merges'
/// inputs), made once.
struct Reference {
    values: (RecordBatch, RecordBatch),
}

#[derive(Debug, Default)]
struct Counts {
    scenarios: BTreeMap<&'static str, usize>,
    processes: usize,
    signalled: usize,
    killed: usize,
    stopped: usize,
    in_use: usize,
    refused: usize,
    complete: usize,
    complete_with_leftovers: usize,
    incomplete: usize,
    absent: usize,
    foreign_refused: usize,
}

struct Campaign {
    root: PathBuf,
    logs: PathBuf,
    /// The schedule's draws (the same for a seed whatever the outcomes).
    rng: Rng,
    /// The checks' own draws (made only for some outcomes).
    check_rng: Rng,
    seed: u64,
    counts: Counts,
    violations: Vec<(String, String)>,
    /// Files and trees no command may change.
    guarded: Vec<(PathBuf, Tree)>,
    /// The root's entries: nothing else may appear beside the folders.
    root_entries: Vec<String>,
    refs: BTreeMap<&'static str, Reference>,
    trial: usize,
    /// How far into a trial its events fall: about a clean run's time
    /// here, 50 to 300 ms.
    horizon_ms: u64,
    /// The same for a merge (shorter: it copies, it computes nothing).
    merge_horizon_ms: u64,
    verbose: bool,
    lane_user_file: BTreeMap<&'static str, Tree>,
}

const USER_FILE: &str = "my-notes.txt";

impl Campaign {
    fn violation(&mut self, key: &str, what: String, trial: &[Done]) {
        let mut text = format!(
            "trial {} (seed {}): {what}\n    processes:",
            self.trial, self.seed
        );
        for d in trial {
            text.push_str(&format!("\n      {}", d.describe()));
        }
        eprintln!("VIOLATION {key}: {text}");
        self.violations.push((key.to_string(), text));
    }

    fn log(&self, done: &[Done]) {
        if self.verbose {
            eprintln!("trial {}:", self.trial);
            for d in done {
                eprintln!("  {}", d.describe());
            }
        }
    }

    fn reference(&self, name: &str) -> &Reference {
        &self.refs[name]
    }

    /// (c), (d) and the racing readers' half of (a), per process
    /// (`any_refusal`: a writer's exit 2 may say anything, e.g. the
    /// refusal of a folder that is not raceway's).
    fn check_processes(&mut self, done: &[Done], any_refusal: bool) {
        for d in done {
            self.counts.processes += 1;
            if d.sent.is_some() {
                self.counts.signalled += 1;
            }
            let err = &d.stderr;
            match d.end {
                End::Hung => self.violation(
                    "(d) a process hung",
                    format!("`{}` ran over {TIMEOUT:?}", d.spec.line()),
                    done,
                ),
                End::Signal(s) => {
                    if d.sent.map(Sig::number) == Some(s) {
                        self.counts.killed += 1;
                    } else {
                        self.violation(
                            "(c) died of a signal nobody sent",
                            format!("`{}` died of signal {s}", d.spec.line()),
                            done,
                        );
                    }
                }
                End::Code(c) => {
                    if ![0, 1, 2, 130, 143].contains(&c) {
                        self.violation(
                            "(c) undocumented exit status",
                            format!("`{}` exited {c}", d.spec.line()),
                            done,
                        );
                    }
                    if (c == 130 && d.sent != Some(Sig::Int))
                        || (c == 143 && d.sent != Some(Sig::Term))
                    {
                        self.violation(
                            "(c) 130/143 without that signal",
                            format!("`{}` exited {c}, sent {:?}", d.spec.line(), d.sent),
                            done,
                        );
                    }
                    if c == 130 || c == 143 {
                        self.counts.stopped += 1;
                        // Stopped, or the signal came once the results were complete
                        // (it still exits 128 + signal, saying so).
                        if d.spec.kind == Kind::Run
                            && !err.contains("stopped by signal")
                            && !err.contains("came as the run finished: the results in")
                        {
                            self.violation(
                                "(c) a stopped run does not say so",
                                format!("`{}` exited {c}: {err}", d.spec.line()),
                                done,
                            );
                        }
                    }
                    if c != 0 && err.trim().is_empty() {
                        self.violation(
                            "(c) nonzero exit without a message",
                            format!("`{}` exited {c} saying nothing", d.spec.line()),
                            done,
                        );
                    }
                    if c == 2 && d.spec.kind != Kind::Reader {
                        if any_refusal {
                            self.counts.refused += 1;
                        } else if err.contains("is in use by raceway (") {
                            self.counts.in_use += 1;
                        } else if [
                            "holds no partial run",
                            "already holds results",
                            "holds an unfinished run",
                            "holds the results of an earlier run",
                            "is not a raceway results folder",
                            // --resume on a finished run (README: an error).
                            "there is nothing to resume",
                            // A run into a folder a killed merge left.
                            "holds an unfinished merge",
                        ]
                        .iter()
                        .any(|m| err.contains(m))
                        {
                            self.counts.refused += 1;
                        } else {
                            self.violation(
                                "(c) a writer failed with an undocumented error",
                                format!("`{}` exited 2: {err}", d.spec.line()),
                                done,
                            );
                        }
                    }
                    if c == 1 && d.spec.args[0] == "diff" {
                        self.violation(
                            "(a) a racing diff saw other values than the clean run's",
                            format!("`{}` exited 1: {err}", d.spec.line()),
                            done,
                        );
                    }
                }
            }
        }
    }

    /// (b): the guarded files and trees, and the root's entries.
    fn check_untouched(&mut self, done: &[Done]) {
        let mut problems = Vec::new();
        for (path, before) in &self.guarded {
            let now = snapshot(path);
            for c in tree_changes(before, &now) {
                problems.push(format!("{}/{c}", path.display()));
            }
        }
        for (lane, before) in &self.lane_user_file {
            let now = user_file_tree(&self.root.join(lane));
            for c in tree_changes(before, &now) {
                problems.push(format!("{lane}/{c}"));
            }
        }
        let mut entries = common::files_in(&self.root);
        entries.retain(|e| !self.root_entries.contains(e));
        for e in entries {
            problems.push(format!("{e} appeared beside the folders"));
        }
        for p in problems {
            self.violation(
                "(b) a file raceway did not write was touched",
                p.replace(&self.root.display().to_string(), "ROOT"),
                done,
            );
        }
    }

    /// (a) for one folder after its trial: complete (its manifest says so)
    /// and equal to the clean run, or clearly incomplete: refused by the
    /// readers and completed by the plain command. `recover` is that
    /// command with `{OUT}` for the folder.
    fn check_folder(&mut self, lane: &str, reference: &str, recover: &[String], done: &[Done]) {
        let dir = self.root.join(lane);
        let state = manifest_state(&dir);
        if state.as_deref() == Some("complete") {
            match self.whole(lane, reference) {
                Ok(()) => {
                    self.counts.complete += 1;
                    if dir.join("parts").exists()
                        || common::files_in(&dir)
                            .iter()
                            .any(|f| f.ends_with(".partial"))
                    {
                        self.counts.complete_with_leftovers += 1;
                    }
                    return;
                }
                Err(why) => self.violation(
                    "(a) the manifest says complete but the folder is not the clean run",
                    format!("{lane}: {why}"),
                    done,
                ),
            }
        }
        if dir.exists() {
            self.counts.incomplete += 1;
        } else {
            self.counts.absent += 1;
        }
        let files = listing(&dir);
        // Clearly incomplete: the readers refuse it (diff: 2, not
        // comparable; plot: nonzero), saying why.
        for args in [
            strings(&["diff", reference, lane]),
            strings(&["plot", lane, "--case", "0"]),
        ] {
            let d = once(&self.root, &self.logs, &args);
            let refused = match d.end {
                End::Code(c) if args[0] == "diff" => c == 2,
                End::Code(c) => c != 0,
                _ => false,
            } && !d.stderr.trim().is_empty();
            if !refused {
                self.violation(
                    "(a) a reader accepted an incomplete folder",
                    format!(
                        "{lane} (manifest state {state:?}; files {files}): `{}` gave {:?} {}",
                        d.spec.line(),
                        d.end,
                        d.stderr.trim()
                    ),
                    done,
                );
            }
        }
        // The plain command completes it: on a copy (the original stays
        // as it is for the next trial) or in place.
        let target = if dir.exists() && self.check_rng.chance(0.7) {
            let copy = self.root.join("recover");
            let _ = std::fs::remove_dir_all(&copy);
            let st = Command::new("cp")
                .arg("-a")
                .arg(&dir)
                .arg(&copy)
                .status()
                .unwrap();
            assert!(st.success(), "cp -a {}", dir.display());
            "recover".to_string()
        } else {
            lane.to_string()
        };
        let args: Vec<String> = recover
            .iter()
            .map(|a| a.replace("{OUT}", &target))
            .collect();
        let d = once(&self.root, &self.logs, &args);
        let result = if d.end == End::Code(0) {
            self.whole(&target, reference)
        } else {
            Err(format!("it gave {:?}: {}", d.end, d.stderr.trim()))
        };
        if let Err(why) = result {
            self.violation(
                "(a) the plain command again does not complete an incomplete folder",
                format!(
                    "{lane} (manifest state {state:?}; files {files}): `{}`: {why}",
                    d.spec.line()
                ),
                done,
            );
        }
        let _ = std::fs::remove_dir_all(self.root.join("recover"));
    }

    /// Whether `lane` is a finished run equal to the clean one: its
    /// manifest says complete, `raceway diff REF DIR` exits 0, and the
    /// values of cases.parquet and spectra.parquet are the clean run's.
    fn whole(&mut self, lane: &str, reference: &str) -> Result<(), String> {
        let dir = self.root.join(lane);
        let state = manifest_state(&dir);
        if state.as_deref() != Some("complete") {
            return Err(format!("manifest state {state:?}"));
        }
        let d = once(&self.root, &self.logs, &strings(&["diff", reference, lane]));
        let vals = values(&dir);
        let equal = vals
            .as_ref()
            .is_ok_and(|v| *v == self.reference(reference).values);
        if d.end == End::Code(0) && equal {
            return Ok(());
        }
        Err(format!(
            "files {}: `{}` gave {:?} {}; {}",
            listing(&dir),
            d.spec.line(),
            d.end,
            d.stderr.trim(),
            match &vals {
                Err(e) => e.clone(),
                Ok(_) if !equal => "the values differ from the clean run's".into(),
                Ok(_) => "the values are the clean run's".into(),
            }
        ))
    }

    /// A user's file in a raceway folder: added once the lane holds a
    /// finished run, and guarded from then on.
    fn maybe_add_user_file(&mut self, lane: &'static str) {
        let dir = self.root.join(lane);
        // Drawn first: the schedule's draws do not depend on outcomes.
        if self.rng.chance(0.5)
            && manifest_state(&dir).as_deref() == Some("complete")
            && !dir.join(USER_FILE).exists()
        {
            std::fs::write(dir.join(USER_FILE), "the rig's notes, not raceway's\n").unwrap();
            self.lane_user_file.insert(lane, user_file_tree(&dir));
        }
    }

    fn fresh(&mut self, lane: &'static str) {
        let _ = std::fs::remove_dir_all(self.root.join(lane));
        self.lane_user_file.remove(lane);
    }

    fn readers(&mut self, lane: &str, reference: &str, sensitivity: bool) -> Vec<Spec> {
        let n = self.rng.below(4);
        (0..n)
            .map(|_| {
                let args = match self.rng.below(if sensitivity { 4 } else { 3 }) {
                    0 => strings(&["diff", reference, lane]),
                    1 => strings(&["plot", lane, "--case", &self.rng.below(4).to_string()]),
                    2 => strings(&["report", lane]),
                    _ => strings(&[
                        "sensitivity",
                        lane,
                        "--bootstrap",
                        "10",
                        "--feature",
                        "rms_ms2",
                    ]),
                };
                Spec {
                    kind: Kind::Reader,
                    args,
                    start_ms: self.rng.below(self.horizon_ms),
                    kill: self.rng.chance(0.25).then(|| {
                        (
                            self.rng.below(self.horizon_ms * 2 / 3),
                            Sig::draw(&mut self.rng),
                        )
                    }),
                }
            })
            .collect()
    }

    /// A signal for a writer of `kind`, within its command's time.
    fn kill(&mut self, p: f64, kind: Kind) -> Option<(u64, Sig)> {
        let horizon = if kind == Kind::Merge {
            self.merge_horizon_ms
        } else {
            self.horizon_ms
        };
        self.rng
            .chance(p)
            .then(|| (self.rng.below(horizon + 1), Sig::draw(&mut self.rng)))
    }

    fn run_args(&mut self, out: &str, shard: Option<&str>, partial: bool) -> Vec<String> {
        let mut a = strings(&["run", SWEEP_FILE, "--out", out]);
        if let Some(s) = shard {
            a.extend(strings(&["--shard", s]));
        }
        a.extend(strings(&[
            "--threads",
            if self.rng.chance(0.5) { "1" } else { "2" },
        ]));
        let u = self.rng.unit();
        let (resume, force) = if partial { (0.4, 0.8) } else { (0.1, 0.4) };
        if u < resume {
            a.push("--resume".into());
        } else if u > force {
            a.push("--force".into());
        }
        a
    }

    fn merge_args(&mut self, inputs: &[&str; 2], out: &str, force: bool) -> Vec<String> {
        let mut a = vec!["merge".to_string()];
        if self.rng.chance(0.5) {
            a.extend(strings(&[inputs[0], inputs[1]]));
        } else {
            a.extend(strings(&[inputs[1], inputs[0]]));
        }
        a.extend(strings(&["--out", out]));
        if force {
            a.push("--force".into());
        }
        a
    }

    /// `recover`: the lane's own plain command (with `{OUT}` for the
    /// folder), unless the folder holds a partial run (then the plain run
    /// of `shard`) or a writer was stopped by a signal (then the last one
    /// stopped again: a run as the plain run, a merge as the same merge).
    fn finish_trial(
        &mut self,
        done: &[Done],
        lane: &'static str,
        reference: &str,
        recover: &[String],
        shard: Option<&str>,
    ) {
        self.log(done);
        let before = self.violations.len();
        self.check_processes(done, false);
        let mut plain_run = strings(&["run", SWEEP_FILE, "--out", "{OUT}"]);
        if let Some(s) = shard {
            plain_run.extend(strings(&["--shard", s]));
        }
        let stopped = done
            .iter()
            .filter(|d| d.spec.kind != Kind::Reader && d.sent.is_some())
            .filter(|d| matches!(d.end, End::Signal(_) | End::Code(130 | 143)))
            .max_by_key(|d| d.spec.start_ms + d.spec.kill.map_or(0, |k| k.0));
        let last_merge = done
            .iter()
            .filter(|d| d.spec.kind == Kind::Merge)
            .max_by_key(|d| d.spec.start_ms);
        let recover = match manifest_state(&self.root.join(lane)).as_deref() {
            Some("running") => plain_run,
            // An unfinished merge is finished by the same merge (a run
            // into it is refused, naming that merge), whichever writer
            // was stopped last.
            Some("merging") => match last_merge {
                Some(d) => merge_again(&d.spec.args, lane),
                None => strings(&["merge", "ref-s0", "ref-s1", "--out", "{OUT}"]),
            },
            _ => match stopped {
                Some(d) if d.spec.kind == Kind::Merge => merge_again(&d.spec.args, lane),
                Some(_) => plain_run,
                None => recover.to_vec(),
            },
        };
        self.check_folder(lane, reference, &recover, done);
        self.check_untouched(done);
        if self.violations.len() > before {
            // Start the lane over: one fault, one report (not a cascade).
            self.fresh(lane);
        }
    }

    /// `run` (fresh, resume, --force), sometimes raced by a second writer
    /// (a run, or a merge into the same folder), with readers; some killed.
    fn trial_run(&mut self) {
        const LANE: &str = "r";
        if self.rng.chance(0.2) {
            self.fresh(LANE);
        }
        self.maybe_add_user_file(LANE);
        let partial = manifest_state(&self.root.join(LANE)).as_deref() == Some("running");
        let mut specs = vec![Spec {
            kind: Kind::Run,
            args: self.run_args(LANE, None, partial),
            start_ms: 0,
            kill: self.kill(0.65, Kind::Run),
        }];
        if self.rng.chance(0.3) {
            let (kind, args) = if self.rng.chance(0.7) {
                (Kind::Run, self.run_args(LANE, None, partial))
            } else {
                (
                    Kind::Merge,
                    self.merge_args(&["ref-s0", "ref-s1"], LANE, true),
                )
            };
            specs.push(Spec {
                kind,
                args,
                start_ms: self.rng.below(self.horizon_ms * 2 / 3),
                kill: self.kill(0.5, kind),
            });
        }
        specs.extend(self.readers(LANE, "ref", true));
        let done = execute(&self.root, &self.logs, &specs);
        let recover = strings(&["run", SWEEP_FILE, "--out", "{OUT}"]);
        self.finish_trial(&done, LANE, "ref", &recover, None);
    }

    /// `merge` of the shards into a new or the same --out, sometimes raced
    /// by a second merge or a run into it, with readers; some killed.
    /// Sometimes the inputs are the shard lanes, which may be unfinished:
    /// then the merge must refuse.
    fn trial_merge(&mut self) {
        const LANE: &str = "m";
        if self.rng.chance(0.35) {
            self.fresh(LANE);
        }
        self.maybe_add_user_file(LANE);
        let lanes_as_inputs =
            self.rng.chance(0.15) && self.root.join("s0").exists() && self.root.join("s1").exists();
        let inputs = if lanes_as_inputs {
            ["s0", "s1"]
        } else {
            ["ref-s0", "ref-s1"]
        };
        let unfinished_input = inputs
            .iter()
            .any(|i| manifest_state(&self.root.join(i)).as_deref() != Some("complete"));
        let force = self.rng.chance(0.4);
        let first = self.merge_args(&inputs, LANE, force);
        let mut specs = vec![Spec {
            kind: Kind::Merge,
            args: first.clone(),
            start_ms: 0,
            kill: self.kill(0.65, Kind::Merge),
        }];
        if self.rng.chance(0.3) {
            let (kind, args) = if self.rng.chance(0.7) {
                let f = self.rng.chance(0.5);
                (Kind::Merge, self.merge_args(&inputs, LANE, f))
            } else {
                let partial = manifest_state(&self.root.join(LANE)).as_deref() == Some("running");
                (Kind::Run, self.run_args(LANE, None, partial))
            };
            specs.push(Spec {
                kind,
                args,
                start_ms: self.rng.below(self.horizon_ms * 2 / 3),
                kill: self.kill(0.5, kind),
            });
        }
        specs.extend(self.readers(LANE, "ref", true));
        let done = execute(&self.root, &self.logs, &specs);
        if unfinished_input {
            for d in &done {
                if d.spec.kind == Kind::Merge && d.end == End::Code(0) {
                    self.violation(
                        "(a) a merge of an unfinished shard succeeded",
                        format!("`{}` exited 0", d.spec.line()),
                        &done,
                    );
                }
            }
        }
        let recover = merge_again(&first, LANE);
        self.finish_trial(&done, LANE, "ref", &recover, None);
    }

    /// `run --shard K/2` into its own folder, sometimes two at once, with
    /// readers; some killed. Checked against the clean shard.
    fn trial_shard(&mut self) {
        let (lane, reference, shard) = if self.rng.chance(0.5) {
            ("s0", "ref-s0", "0/2")
        } else {
            ("s1", "ref-s1", "1/2")
        };
        if self.rng.chance(0.25) {
            self.fresh(lane);
        }
        let partial = manifest_state(&self.root.join(lane)).as_deref() == Some("running");
        let mut specs = vec![Spec {
            kind: Kind::Run,
            args: self.run_args(lane, Some(shard), partial),
            start_ms: 0,
            kill: self.kill(0.7, Kind::Run),
        }];
        if self.rng.chance(0.25) {
            let args = self.run_args(lane, Some(shard), partial);
            specs.push(Spec {
                kind: Kind::Run,
                args,
                start_ms: self.rng.below(self.horizon_ms * 2 / 3),
                kill: self.kill(0.5, Kind::Run),
            });
        }
        specs.extend(self.readers(lane, reference, false));
        let done = execute(&self.root, &self.logs, &specs);
        let recover = strings(&["run", SWEEP_FILE, "--out", "{OUT}", "--shard", shard]);
        self.finish_trial(&done, lane, reference, &recover, Some(shard));
    }

    /// A user's folder that is not raceway's, given as --out: refused,
    /// left byte-identical.
    fn trial_foreign(&mut self) {
        const LANE: &str = "proj";
        let dir = self.root.join(LANE);
        let _ = std::fs::remove_dir_all(&dir);
        let variant = self.rng.below(6);
        let user_files: &[(&str, &str)] = match variant {
            0..=2 => &[("parts/bracket.step", "x\n")],
            3 => &[("data.csv", "t,a\n0,1\n"), ("cad/housing.step", "y\n")],
            4 => &[("set-aside/keep.txt", "mine\n"), ("notes.md", "# rig\n")],
            _ => &[
                ("parts/bracket.step", "x\n"),
                ("plots/fig.png", "not a png\n"),
            ],
        };
        for (f, text) in user_files {
            let p = dir.join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        }
        let before = tree(&dir);
        let args = match variant {
            0 | 3 => strings(&["run", SWEEP_FILE, "--out", LANE]),
            1 | 4 => strings(&["run", SWEEP_FILE, "--out", LANE, "--force"]),
            2 => strings(&["merge", "ref-s0", "ref-s1", "--out", LANE]),
            _ => strings(&["merge", "ref-s0", "ref-s1", "--out", LANE, "--force"]),
        };
        let d = once(&self.root, &self.logs, &args);
        let done = [d];
        self.log(&done);
        self.check_processes(&done, true);
        let changes = tree_changes(&before, &tree(&dir));
        let refused = done[0].end == End::Code(2);
        if !changes.is_empty() {
            self.violation(
                "(b) a user's folder given as --out was changed",
                format!(
                    "`mkdir {LANE}; {}` then `{}`: {}",
                    user_files
                        .iter()
                        .map(|(f, text)| format!("echo '{}' > {LANE}/{f}", text.trim()))
                        .collect::<Vec<_>>()
                        .join("; "),
                    done[0].spec.line(),
                    changes.join(", ")
                ),
                &done,
            );
        }
        if !refused {
            self.violation(
                "(b) a user's folder given as --out was not refused",
                format!("`{}` gave {:?}", done[0].spec.line(), done[0].end),
                &done,
            );
        } else if changes.is_empty() {
            self.counts.foreign_refused += 1;
        }
        self.check_untouched(&done);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The same merge into `{OUT}` for `lane`, of the finished shards (an
/// unfinished input cannot complete anything).
fn merge_again(args: &[String], lane: &str) -> Vec<String> {
    args.iter()
        .map(|a| match a.as_str() {
            "s0" => "ref-s0".to_string(),
            "s1" => "ref-s1".to_string(),
            a if a == lane => "{OUT}".to_string(),
            a => a.to_string(),
        })
        .collect()
}

/// A folder's tree, or a file as a one-entry tree (empty when absent).
fn snapshot(path: &Path) -> Tree {
    if path.is_dir() {
        return tree(path);
    }
    let mut t = Tree::new();
    if let Ok(meta) = std::fs::metadata(path) {
        t.insert(
            PathBuf::new(),
            Some((
                std::fs::read(path).unwrap_or_default(),
                meta.modified().unwrap(),
            )),
        );
    }
    t
}

/// The user's file of a lane (empty when absent).
fn user_file_tree(dir: &Path) -> Tree {
    snapshot(&dir.join(USER_FILE))
}

fn listing(dir: &Path) -> String {
    if !dir.exists() {
        return "(no folder)".into();
    }
    let mut v: Vec<String> = tree(dir)
        .into_iter()
        .map(|(p, f)| {
            let mut s = p.display().to_string();
            if f.is_none() {
                s.push('/');
            }
            s
        })
        .collect();
    v.truncate(40);
    format!("[{}]", v.join(", "))
}

#[test]
fn runs_merges_and_readers_raced_and_killed_leave_whole_or_clearly_incomplete_folders() {
    let t_start = Instant::now();
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("work");
    let logs = tmp.path().join("logs");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::create_dir_all(&logs).unwrap();
    std::fs::write(root.join(SWEEP_FILE), SWEEP).unwrap();

    // The clean runs, once.
    let mut refs = BTreeMap::new();
    let mut t_run = Duration::ZERO;
    for (name, shard) in [
        ("ref", None),
        ("ref-s0", Some("0/2")),
        ("ref-s1", Some("1/2")),
    ] {
        let mut args = strings(&["run", SWEEP_FILE, "--out", name]);
        if let Some(s) = shard {
            args.extend(strings(&["--shard", s]));
        }
        let d = once(&root, &logs, &args);
        assert_eq!(d.end, End::Code(0), "{}", d.describe());
        if shard.is_none() {
            t_run = Duration::from_secs_f64(d.secs);
        }
        let values = values(&root.join(name)).unwrap();
        assert!(values.0.num_rows() > 0 && values.1.num_rows() > 0);
        refs.insert(name, Reference { values });
    }
    assert_eq!(
        refs["ref-s0"].values.0.num_rows() + refs["ref-s1"].values.0.num_rows(),
        refs["ref"].values.0.num_rows()
    );
    let t_refs = t_start.elapsed();
    let horizon_ms = (t_run.as_millis() as u64 * 13 / 10).clamp(50, 300);
    // A clean merge, timed: the merge lane starts with it.
    let d = once(
        &root,
        &logs,
        &strings(&["merge", "ref-s0", "ref-s1", "--out", "m"]),
    );
    assert_eq!(d.end, End::Code(0), "{}", d.describe());
    let merge_horizon_ms = ((d.secs * 1.3e3) as u64).clamp(20, 300);
    // A user's file in the merged shards and the reference (raceway folders
    // only read), and sentinels beside the folders.
    for dir in ["ref", "ref-s0", "ref-s1"] {
        std::fs::write(root.join(dir).join(USER_FILE), "mine\n").unwrap();
    }
    std::fs::write(root.join("sentinel.txt"), "beside the results\n").unwrap();
    std::fs::create_dir_all(root.join("user/parts")).unwrap();
    std::fs::write(root.join("user/parts/bracket.step"), "x\n").unwrap();
    std::fs::write(root.join(".hidden.partial"), "a user's, not raceway's\n").unwrap();
    let guarded: Vec<(PathBuf, Tree)> = [
        "ref",
        "ref-s0",
        "ref-s1",
        "user",
        SWEEP_FILE,
        "sentinel.txt",
        ".hidden.partial",
    ]
    .iter()
    .map(|p| (root.join(p), snapshot(&root.join(p))))
    .collect();

    let seed = std::env::var("RACEWAY_CAMPAIGN_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| Rng::from_time().next());
    let trials_given = std::env::var("RACEWAY_CAMPAIGN_TRIALS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok());
    let trials = trials_given.unwrap_or(DEFAULT_TRIALS);
    eprintln!(
        "campaign: seed {seed} (replay: RACEWAY_CAMPAIGN_SEED={seed}), {trials} trials; references in {:.1} s \
         (a clean run {:.0} ms: events within {horizon_ms} ms, a merge's kills within {merge_horizon_ms} ms)",
        t_refs.as_secs_f64(),
        t_run.as_secs_f64() * 1e3
    );
    let mut c = Campaign {
        root: root.clone(),
        logs: logs.clone(),
        rng: Rng(seed),
        check_rng: Rng(seed ^ 0x5eed_c4ec_0000_0001),
        seed,
        counts: Counts::default(),
        violations: Vec::new(),
        guarded,
        root_entries: [
            SWEEP_FILE,
            "sentinel.txt",
            ".hidden.partial",
            "user",
            "ref",
            "ref-s0",
            "ref-s1",
            "r",
            "m",
            "s0",
            "s1",
            "proj",
            "recover",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        refs,
        trial: 0,
        horizon_ms,
        merge_horizon_ms,
        verbose: std::env::var_os("RACEWAY_CAMPAIGN_VERBOSE").is_some(),
        lane_user_file: BTreeMap::new(),
    };
    let t_campaign = Instant::now();
    let mut ran = 0;
    for trial in 0..trials {
        if trials_given.is_none() && t_campaign.elapsed() > DEFAULT_BUDGET {
            eprintln!("campaign: time budget spent after {trial} trials");
            break;
        }
        c.trial = trial;
        let u = c.rng.unit();
        let scenario = if u < 0.4 {
            c.trial_run();
            "run"
        } else if u < 0.7 {
            c.trial_merge();
            "merge"
        } else if u < 0.9 {
            c.trial_shard();
            "shard"
        } else {
            c.trial_foreign();
            "foreign"
        };
        *c.counts.scenarios.entry(scenario).or_default() += 1;
        ran += 1;
    }
    let k = &c.counts;
    let mut by_key: BTreeMap<&str, usize> = BTreeMap::new();
    for (key, _) in &c.violations {
        *by_key.entry(key.as_str()).or_default() += 1;
    }
    eprintln!(
        "campaign: seed {seed}, {ran} trials in {:.1} s ({:?}); {} processes, {} signalled, \
         {} killed, {} stopped 130/143, {} refused in use, {} other refusals; folders: {} complete \
         ({} with leftovers), {} incomplete, {} absent; {} foreign folders refused; {} violations {:?}",
        t_campaign.elapsed().as_secs_f64(),
        k.scenarios,
        k.processes,
        k.signalled,
        k.killed,
        k.stopped,
        k.in_use,
        k.refused,
        k.complete,
        k.complete_with_leftovers,
        k.incomplete,
        k.absent,
        k.foreign_refused,
        c.violations.len(),
        by_key
    );
    if !c.violations.is_empty() {
        let mut text = format!(
            "{} violation(s) in {ran} trials; replay with RACEWAY_CAMPAIGN_SEED={seed}:\n",
            c.violations.len()
        );
        // The first of each kind, then the count.
        for key in by_key.keys() {
            let first = c.violations.iter().find(|(k, _)| k == key).unwrap();
            text.push_str(&format!(
                "\n{key} ({}x), first:\n  {}\n",
                by_key[key], first.1
            ));
        }
        panic!("{text}");
    }
    // The campaign exercised what it claims to.
    if ran >= 100 {
        assert!(
            k.signalled >= 20,
            "only {} processes were signalled",
            k.signalled
        );
        assert!(
            k.incomplete >= 5,
            "only {} incomplete folders were seen",
            k.incomplete
        );
        assert!(k.in_use >= 1, "no second writer ever met the folder lock");
        assert!(k.complete >= 20, "only {} complete folders", k.complete);
    }
}
