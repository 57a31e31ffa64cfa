//! The command line: argument parsing, dispatch to the library, and what
//! each command prints and exits with.
//!
//! `raceway run [SWEEP.toml]` validates a sweep file, runs its cases in
//! parallel and writes `cases.parquet`, `spectra.parquet` and `summary.json`
//! to `results/<name>/`; with no file it runs the paper's speed sweep, which
//! is compiled in. `raceway plan SWEEP.toml` lists the cases without running.
//! `raceway plot DIR` draws a results folder's figures and `raceway report
//! DIR` writes its self-contained report.html.

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};

mod progress;
mod signals;

use raceway::analysis::{ci, diff, plot, render, report};
use raceway::error::chain as error_chain;
use raceway::run::{self, shard};
use raceway::store::merge;
use raceway::store::parts::Mode;
use raceway::sweep::plan;
use raceway::sweep::{self, Sweep};
use raceway::text::count;
use raceway::{Error, Result};

/// `sweeps/paper-speed.toml`, compiled in so that a fresh clone runs with no
/// files: the paper's Table 2 (MODEL.md §8).
const EMBEDDED_SWEEP: &str = include_str!("../../../sweeps/paper-speed.toml");
/// How the embedded sweep is named in messages and summaries.
const EMBEDDED_NAME: &str = "paper-speed.toml (embedded)";

/// Exit status when every case ran but some failed (results are written).
const EXIT_CASES_FAILED: u8 = 1;
/// Exit status for an invalid sweep file or an I/O error (nothing written).
const EXIT_ERROR: u8 = 2;
/// Exit status of `raceway plot` when no case finished ok (nothing drawn).
const EXIT_NOTHING_TO_PLOT: u8 = 1;

/// The exit status of a command that failed with `e`: 1 for nothing to
/// plot, 2 for everything else (an invalid file or argument, an I/O error,
/// a folder refused, damaged or in use, a run refused by its estimates).
fn exit_code(e: &Error) -> u8 {
    match e {
        Error::NothingToPlot { .. } => EXIT_NOTHING_TO_PLOT,
        Error::InvalidFile(_)
        | Error::FolderInUse { .. }
        | Error::Io { .. }
        | Error::NotOwned { .. }
        | Error::Damaged { .. }
        | Error::Refused { .. }
        | Error::OverMemory { .. }
        | Error::TooLong { .. }
        | Error::InvalidArgument { .. }
        | Error::Other(_) => EXIT_ERROR,
        // `Error` is `#[non_exhaustive]`: a variant added to the library
        // later is an error until it is given its status here.
        _ => EXIT_ERROR,
    }
}

#[derive(Debug, Parser)]
#[command(
    name = "raceway",
    version,
    about = "Parameter sweeps of a ball bearing with a distributed outer-race defect",
    after_help = "Exit status: 0 all cases ok; 1 the sweep ran but some cases failed \
                  (results written, failures recorded); 2 invalid sweep file or I/O error; \
                  130/143 stopped by SIGINT/SIGTERM (finished cases committed: run again to resume)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fit the model's unknowns to a rig's measured features (MODEL.md §10):
    /// writes calibration.json, trace.parquet, calibrated.toml (and
    /// calibrated-<variant>.toml per other variant), calibration.png and
    /// profile.png to results/<name>-calibration/.
    Calibrate {
        /// The calibration file (see sweeps/README.md, "Calibration").
        file: PathBuf,
        /// Output folder [default: results/<name>-calibration]
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Cross-validate: one refit per fitted row without it (as
        /// `[fit] cross_validate = "leave-one-out"`).
        #[arg(long)]
        cross_validate: bool,
        /// Worker threads [default: all cores]
        #[arg(long, value_name = "N")]
        threads: Option<NonZeroUsize>,
    },
    /// Run a sweep and write results/<name>/ (cases.parquet, spectra.parquet, summary.json).
    Run {
        /// The sweep file; without it, the embedded paper speed sweep
        /// (sweeps/paper-speed.toml) runs.
        sweep: Option<PathBuf>,
        /// Results folder [default: results/<name>, or
        /// results/<name>/shard-K-of-N with --shard]
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Worker threads [default: all cores]
        #[arg(long, value_name = "N")]
        threads: Option<NonZeroUsize>,
        /// Resume the partial run in the results folder (an error if there
        /// is none); running the same command again also resumes.
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        /// Start over: delete the results (finished or partial) in the folder.
        #[arg(long)]
        force: bool,
        /// Run only shard K of N (counting from 0), or `auto` from Slurm
        /// array or Kubernetes Indexed Job variables.
        #[arg(long, value_name = "K/N|auto")]
        shard: Option<String>,
        /// Number of shards for `--shard auto` on Kubernetes (the Job's completions).
        #[arg(long, value_name = "N", requires = "shard")]
        shards: Option<usize>,
        /// Refuse to start a run whose estimated peak memory is above SIZE
        /// (e.g. 8G, 512M) [default: 75% of the machine's memory]
        #[arg(long, value_name = "SIZE", value_parser = run::memory::parse_size)]
        max_memory: Option<u64>,
        /// Run even when the estimated run time is above a week of wall
        /// time on the chosen threads (without it such a run is refused:
        /// usually a slip such as settle_s = 1e9).
        #[arg(long)]
        allow_long: bool,
    },
    /// Figures of a results folder (written to DIR/plots/): each case's
    /// spectrum, envelope spectrum and waveform; sweep charts; bifurcation diagram.
    Plot {
        /// The results folder of `raceway run`.
        dir: PathBuf,
        /// Only this case.
        #[arg(long, value_name = "ID", conflicts_with = "filter")]
        case: Option<usize>,
        /// Only the cases matching KEY=VALUE[,KEY=VALUE...], e.g. 'speed_rpm=1200,defect_amplitude_um=10'.
        #[arg(long = "where", value_name = "KEY=VALUE,...")]
        filter: Option<String>,
        /// Image format.
        #[arg(long, value_enum, default_value = "png")]
        format: render::Format,
        /// Linear amplitude axes for the spectra [default: logarithmic].
        #[arg(long)]
        linear: bool,
        /// Sweep charts: the parameter on the x axis [default: speed_rpm, or the first varying key].
        #[arg(long, value_name = "KEY")]
        x: Option<String>,
        /// Sweep charts: one line per value of this parameter [default: the next varying key].
        #[arg(long, value_name = "KEY")]
        by: Option<String>,
        /// Sweep charts: the features, comma-separated [default: bpfo_peak_amp_ms2,rms_ms2,env_bpfo_amp_ms2sq,kurtosis].
        #[arg(long, value_name = "NAMES", value_delimiter = ',')]
        features: Vec<String>,
        /// Output folder [default: DIR/plots].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Write DIR/report.html: a self-contained report of a results folder
    /// (or of a calibration folder: its fit, rows and figure).
    Report {
        /// The results folder of `raceway run` or `raceway calibrate`.
        dir: PathBuf,
        /// Output file [default: DIR/report.html].
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Merge the results folders of the shards of one sweep into one.
    Merge(MergeArgs),
    /// Compare two results folders case by case (matched by parameters);
    /// exit 0 same within tolerance, 1 different, 2 not comparable.
    Diff(DiffArgs),
    /// Global sensitivity indices of a Saltelli or Morris design's results:
    /// writes sensitivity.json, sensitivity.parquet and
    /// plots/sensitivity-<feature>.png.
    Sensitivity(SensitivityArgs),
    /// Validate a sweep and list its cases without running them, with the
    /// run's estimated peak memory and run time.
    Plan {
        /// The sweep file; without it, the embedded paper speed sweep.
        sweep: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Threads to validate on, and to estimate the run's memory and
        /// time for [default: all cores]
        #[arg(long, value_name = "N")]
        threads: Option<NonZeroUsize>,
    },
    // Files to start from and tools for editors and shells (issue 14).
    /// Print the JSON Schema (draft 2020-12) of the sweep file or the
    /// calibration file (shipped as sweeps/raceway.schema.json and
    /// sweeps/raceway-calibration.schema.json), for editors and validators.
    Schema {
        /// Which file format.
        #[arg(value_enum, default_value = "sweep")]
        format: SchemaFormat,
    },
    /// Write a commented sweep file to start from: every key at its
    /// default, commented out, with its unit and range (or a copy of a
    /// shipped sweep with --from). Never overwrites a file.
    Init {
        /// The sweep's name, written to NAME.toml (or a path ending in
        /// .toml, named by its stem) [default: sweep, or SHIPPED's name]
        name: Option<String>,
        /// Copy the shipped sweep SHIPPED instead (a file of sweeps/, e.g.
        /// paper-speed, faults, paper-calibration).
        #[arg(long, value_name = "SHIPPED")]
        from: Option<String>,
    },
    /// Print the completion script of a shell, e.g.
    /// `raceway completions bash > ~/.local/share/bash-completion/completions/raceway`.
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff), e.g. `raceway man > raceway.1; man ./raceway.1`.
    Man,
}

/// `raceway schema`'s file formats.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum SchemaFormat {
    /// A sweep file (`raceway run`, `raceway plan`).
    Sweep,
    /// A calibration file (`raceway calibrate`).
    Calibration,
    /// A results folder's summary.json (`raceway run`, `raceway merge`).
    Summary,
    /// A results folder's manifest.json (`raceway run`, `raceway merge`).
    Manifest,
}

/// `raceway diff`'s report formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum DiffFormat {
    /// A readable table.
    Text,
    /// JSON (the same facts as the table).
    Json,
    /// JUnit XML: one test case per compared column and per case that
    /// appeared or vanished (GitLab, Jenkins, Azure test reports).
    Junit,
    /// Markdown: a summary line and a table of the moved columns (a
    /// GitHub job summary, a merge-request comment).
    Markdown,
}

/// `raceway diff` arguments.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Compared: status and error exactly; every feature column and steps, \
rejected_steps, rhs_evals within |a-b| <= atol + rtol*max(|a|,|b|) (NaN equals NaN and a \
missing value). Not compared: case_id, wall_s. Cases are matched on every parameter but the \
--ignore keys, e.g. `raceway diff A B --ignore step_s --rtol 1e-4`: did halving the step move \
anything beyond 1e-4?\nExit status: 0 same within tolerance; 1 values moved or cases \
appeared/vanished; 2 the inputs cannot be read or compared.\nIn GitHub Actions \
(GITHUB_ACTIONS=true) and without --format, the text report also goes to the job summary \
($GITHUB_STEP_SUMMARY, as Markdown) and each moved column becomes an ::error annotation."
)]
struct DiffArgs {
    /// Baseline results folder (or its cases.parquet).
    baseline: PathBuf,
    /// New results folder (or its cases.parquet).
    new: PathBuf,
    /// Relative tolerance of every compared column.
    #[arg(long, default_value_t = diff::DEFAULT_RTOL)]
    rtol: f64,
    /// Absolute tolerance of every compared column.
    #[arg(long, default_value_t = diff::DEFAULT_ATOL)]
    atol: f64,
    /// Relative tolerance of one column, e.g. --column kurtosis=1e-6 (repeatable).
    #[arg(long = "column", value_name = "COL=RTOL")]
    columns: Vec<String>,
    /// Match cases on every parameter except this sweep key, e.g. --ignore step_s
    /// to compare two runs at two steps (repeatable, or comma-separated:
    /// --ignore step_s,record_s); their values are shown side by side.
    #[arg(long, value_name = "KEY", value_delimiter = ',')]
    ignore: Vec<String>,
    /// The report's format [default: text].
    #[arg(long, value_enum, conflicts_with = "json")]
    format: Option<DiffFormat>,
    /// Print JSON instead of a table (the same as --format json).
    #[arg(long)]
    json: bool,
}

/// `raceway sensitivity` arguments.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Saltelli designs: first-order (Saltelli 2010) and total (Jansen) Sobol indices, \
second order when sampled; Morris designs: mu, mu* and sigma of the elementary effects. \
Intervals: percentile bootstrap over base points (trajectories), 95 %, seeded. \
Base points (trajectories) with a failed or missing case are left out, with a warning. \
The bootstrap is bounded: at most 1 GiB of replicates (resamples × indices × 8 bytes) and \
about 10 min by its estimate; beyond, it is refused with the --bootstrap that fits.\n\
Exit status: 0 written; 1 written, but a feature has no indices for want of usable base points \
(trajectories), the reason printed; 2 not a sensitivity design, the bootstrap above its bound, \
or the folder cannot be read."
)]
struct SensitivityArgs {
    /// The results folder of `raceway run` (or `raceway merge`).
    results: PathBuf,
    /// A feature column to analyse (repeatable) [default: bpfo_peak_amp_ms2,
    /// env_bpfo_amp_ms2sq, kurtosis, rms_ms2].
    #[arg(long = "feature", value_name = "COL", value_delimiter = ',')]
    features: Vec<String>,
    /// Bootstrap resamples for the intervals (0: none); bounded by 1 GiB
    /// of replicates and about 10 min.
    #[arg(long, value_name = "N", default_value_t = raceway::analysis::sensitivity::DEFAULT_BOOTSTRAP)]
    bootstrap: usize,
    /// The bootstrap's seed.
    #[arg(long, value_name = "N", default_value_t = raceway::analysis::sensitivity::DEFAULT_SEED)]
    seed: u64,
    /// Print JSON (sensitivity.json's content) instead of a table.
    #[arg(long)]
    json: bool,
    /// Where the files go [default: the results folder].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// Runs `raceway sensitivity`: writes the files, prints the indices.
fn sensitivity_command(args: &SensitivityArgs) -> Result<ExitCode> {
    use raceway::analysis::sensitivity;
    let out = args.out.clone().unwrap_or_else(|| args.results.clone());
    // The lock first: written into the results folder, the files must be
    // of what was read under the same lock (no run or merge in between).
    // --out is claimed (new, empty, or raceway's; one it created and the
    // analysis refused is removed again); a results folder that does not
    // exist is not created: analyse says what is wrong with it.
    let _claim = if args.out.is_some() {
        Some(raceway::store::ownership::claim(
            &out,
            &sensitivity::output::SENSITIVITY_FOLDER,
        )?)
    } else {
        None
    };
    let _lock = if args.out.is_none() && out.is_dir() {
        Some(raceway::store::lock::FolderLock::acquire(&out)?)
    } else {
        None
    };
    let (analysis, sweep) = sensitivity::analyse(&sensitivity::Options {
        dir: args.results.clone(),
        features: args.features.clone(),
        bootstrap: args.bootstrap,
        seed: args.seed,
    })?;
    for w in &analysis.warnings {
        say!("raceway sensitivity: warning: {w}");
    }
    let files = sensitivity::output::write(&out, &sweep, &analysis)?;
    let mut text = if args.json {
        format!(
            "{}\n",
            serde_json::to_string_pretty(&analysis).map_err(anyhow::Error::from)?
        )
    } else {
        analysis.text()
    };
    if !args.json {
        text.push_str(&format!(
            "\nraceway sensitivity: {}:\n",
            count(files.len(), "file", "files")
        ));
        for f in &files {
            text.push_str(&format!("  {}\n", f.display()));
        }
    }
    emit(&text)?;
    // A feature with no usable base point (trajectory) has no indices: the
    // files say so, and so does the exit status.
    let unusable = analysis.unusable_features();
    for (feature, why) in &unusable {
        say!("raceway sensitivity: no indices of {feature}: {why}");
    }
    if unusable.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        Ok(ExitCode::from(EXIT_CASES_FAILED))
    }
}

/// `raceway merge` arguments.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Exit status: 0 merged, all cases ok; 1 merged, some cases failed; \
                        2 the folders cannot be merged (the reason is printed)."
)]
struct MergeArgs {
    /// The shards' results folders.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// The merged results folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Replace a finished results folder at --out.
    #[arg(long)]
    force: bool,
}

/// The sweep and its file's text, its cases validated on at most
/// `threads` threads (`--threads` limits the validation too).
fn load_with_text(path: Option<&PathBuf>, threads: usize) -> Result<(Sweep, String)> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|i| format!("raceway-validate-{i}"))
        .build()
        .context("starting the validation threads")?;
    pool.install(|| match path {
        Some(p) => sweep::load_with_progress(p, &validation_progress),
        None => Ok((
            Sweep::parse(EMBEDDED_NAME, EMBEDDED_SWEEP)?,
            EMBEDDED_SWEEP.to_string(),
        )),
    })
}

/// One line on stderr about the validation of a big sweep's cases.
fn validation_progress(v: &sweep::Validation) {
    let percent = 100.0 * v.done as f64 / v.total.max(1) as f64;
    let rate = v.done as f64 / v.elapsed.as_secs_f64().max(1e-9);
    if v.done < v.total {
        let eta_s = (v.total - v.done) as f64 / rate.max(1e-9);
        say!(
            "raceway: validating {}: {} done ({percent:.0}%), {rate:.0} cases/s, about {eta_s:.0} s left",
            count(v.total, "case", "cases"),
            v.done
        );
    } else {
        say!(
            "raceway: validated {} in {:.1} s",
            count(v.total, "case", "cases"),
            v.elapsed.as_secs_f64()
        );
    }
}

/// Writes to stdout; a closed pipe (`raceway plan x | head`) is not an error.
fn emit(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::io("writing to", "stdout", e))
        }
        _ => Ok(()),
    }
}

/// Runs `raceway diff`: 0 same, 1 different (errors are 2, from main).
fn diff_command(args: &DiffArgs) -> Result<ExitCode> {
    let tol = diff::Tolerances::new(args.rtol, args.atol, &args.columns)?;
    let ignore = diff::ignored_keys(&args.ignore)?;
    let report = diff::diff(&args.baseline, &args.new, tol, &ignore)?;
    let format = match (args.format, args.json) {
        (Some(f), _) => f,
        (None, true) => DiffFormat::Json,
        (None, false) => DiffFormat::Text,
    };
    let out = match format {
        DiffFormat::Text => diff::text(&report),
        DiffFormat::Json => format!(
            "{}\n",
            serde_json::to_string_pretty(&diff::json(&report)).map_err(anyhow::Error::from)?
        ),
        DiffFormat::Junit => ci::junit(&report),
        DiffFormat::Markdown => ci::markdown(&report),
    };
    emit(&out)?;
    if args.format.is_none() && !args.json && github_actions() {
        github_summary(&report)?;
    }
    Ok(if report.same() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Whether this runs as a GitHub Actions step (`GITHUB_ACTIONS=true`).
fn github_actions() -> bool {
    std::env::var_os("GITHUB_ACTIONS").is_some_and(|v| v == "true")
}

/// In GitHub Actions: the Markdown report appended to the job summary
/// (`$GITHUB_STEP_SUMMARY`, the file the runner gives every step for this;
/// skipped when unset) and the `::error` annotations printed (the runner
/// reads workflow commands from stdout).
fn github_summary(report: &diff::DiffReport) -> Result<()> {
    if let Some(path) = std::env::var_os("GITHUB_STEP_SUMMARY").filter(|p| !p.is_empty()) {
        use std::io::Write;
        let path = PathBuf::from(path);
        std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(&path)
            .and_then(|mut f| writeln!(f, "{}", ci::markdown(report)))
            .map_err(|e| Error::io("appending the job summary to", &path, e))?;
    }
    emit(&ci::github_annotations(report))
}

/// Runs `raceway merge`: 0 all cases ok, 1 some failed.
fn merge_command(args: &MergeArgs) -> Result<ExitCode> {
    let merged = merge::merge(&args.dirs, &args.out, args.force)?;
    let assembled = &merged.assembled;
    let mut text = format!(
        "raceway merge: {}, {} ({} ok, {} failed); results:\n",
        count(merged.shards, "shard", "shards"),
        count(assembled.total, "case", "cases"),
        assembled.total - assembled.failed,
        assembled.failed
    );
    for f in &assembled.files {
        text.push_str(&format!("  {}\n", f.display()));
    }
    emit(&text)?;
    Ok(if assembled.failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Schema { format } => schema_command(format),
        Command::Init { name, from } => init_command(name.as_deref(), from.as_deref()),
        Command::Completions { shell } => completions_command(shell),
        Command::Man => man_command(),
        Command::Diff(args) => diff_command(&args),
        Command::Plan {
            sweep,
            json,
            threads,
        } => plan_command(sweep.as_ref(), json, threads),
        Command::Plot {
            dir,
            case,
            filter,
            format,
            linear,
            x,
            by,
            features,
            out,
        } => plot_command(plot::PlotOptions {
            dir,
            case,
            filter,
            format,
            linear,
            x,
            by,
            features,
            out,
        }),
        Command::Report { dir, out } => report_command(&dir, out),
        Command::Merge(args) => merge_command(&args),
        Command::Sensitivity(args) => sensitivity_command(&args),
        Command::Calibrate {
            file,
            out,
            cross_validate,
            threads,
        } => calibrate_command(&file, out, cross_validate, threads),
        Command::Run {
            sweep: sweep_path,
            out,
            threads,
            resume,
            force,
            shard,
            shards,
            max_memory,
            allow_long,
        } => run_command(RunRequest {
            sweep_path,
            out,
            threads,
            resume,
            force,
            shard,
            shards,
            max_memory,
            allow_long,
        }),
    }
}

/// Runs `raceway plan`: the cases, the estimates, to stdout.
fn plan_command(
    sweep: Option<&PathBuf>,
    json: bool,
    threads: Option<NonZeroUsize>,
) -> Result<ExitCode> {
    let threads = thread_count(threads);
    let sweep = load_with_text(sweep, threads)?.0;
    if let Some(note) = plan::unresolved_lines_note(&sweep) {
        say!("raceway: {note}");
    }
    for d in sweep::inert::inert_depths(&sweep).0 {
        say!(
            "{}",
            progress::inert_depth_text(&d.cases, d.depth_set_um, &d.felt_um)
        );
    }
    let memory = run::plan_memory(&sweep, threads);
    let stdout = std::io::stdout().lock();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout);
    let written = if json {
        plan::write_json(&sweep, &memory, &mut out)
    } else {
        plan::write_text(&sweep, &memory, &mut out)
    }
    .and_then(|()| std::io::Write::flush(&mut out));
    match written {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::io("writing to", "stdout", e))
        }
        _ => Ok(ExitCode::SUCCESS),
    }
}

/// Runs `raceway plot`: 0 written, 1 nothing to plot.
fn plot_command(options: plot::PlotOptions) -> Result<ExitCode> {
    let plotted = plot::plot(&options);
    let (files, notes) = match plotted {
        Err(e @ Error::NothingToPlot { .. }) => {
            say!("raceway plot: {e}");
            return Ok(ExitCode::from(exit_code(&e)));
        }
        other => other?,
    };
    for n in notes {
        say!("raceway plot: {n}");
    }
    let mut text = format!(
        "raceway plot: {}:\n",
        count(files.len(), "figure", "figures")
    );
    for f in &files {
        text.push_str(&format!("  {}\n", f.display()));
    }
    emit(&text)?;
    Ok(ExitCode::SUCCESS)
}

/// Runs `raceway report` (of a results or a calibration folder).
fn report_command(dir: &std::path::Path, out: Option<PathBuf>) -> Result<ExitCode> {
    let out = out.unwrap_or_else(|| dir.join("report.html"));
    if raceway::analysis::calibration_report::is_calibration(dir) {
        raceway::analysis::calibration_report::write(dir, &out)?;
    } else {
        report::write(dir, &out)?;
    }
    emit(&format!("raceway report: {}\n", out.display()))?;
    Ok(ExitCode::SUCCESS)
}

/// `raceway run`'s arguments.
struct RunRequest {
    sweep_path: Option<PathBuf>,
    out: Option<PathBuf>,
    threads: Option<NonZeroUsize>,
    resume: bool,
    force: bool,
    shard: Option<String>,
    shards: Option<usize>,
    max_memory: Option<u64>,
    allow_long: bool,
}

/// Runs `raceway run`: 0 all cases ok, 1 some failed, 128 + signal stopped.
fn run_command(request: RunRequest) -> Result<ExitCode> {
    let RunRequest {
        sweep_path,
        out,
        threads,
        resume,
        force,
        shard,
        shards,
        max_memory,
        allow_long,
    } = request;
    let threads = thread_count(threads);
    let (sweep, sweep_text) = load_with_text(sweep_path.as_ref(), threads)?;
    if let Some(note) = plan::unresolved_lines_note(&sweep) {
        say!("raceway: {note}");
    }
    let shard = shard
        .map(|s| shard::parse(&s, shards, &|k| std::env::var(k).ok()))
        .transpose()?;
    let out_given = out.is_some();
    let out_dir = out.unwrap_or_else(|| run::default_out_dir(&sweep, shard));
    let mode = match (resume, force) {
        (true, _) => Mode::Resume,
        (_, true) => Mode::Force,
        _ => Mode::Default,
    };
    let (stop, which) = signals::signals()?;
    let report = run::run(
        &sweep,
        &run::RunOptions::new(out_dir.clone(), sweep_text)
            .threads(threads)
            .mode(mode)
            .shard(shard)
            .max_memory_bytes(max_memory)
            .stop(stop)
            .allow_long(allow_long)
            .events(Arc::new(progress::Stderr::default())),
    )?;
    let signal = which.load(std::sync::atomic::Ordering::Relaxed) as i32;
    if let Some(committed) = report.interrupted {
        let mut again = String::from("raceway run");
        if let Some(p) = &sweep_path {
            again.push_str(&format!(" {}", p.display()));
        }
        if out_given {
            again.push_str(&format!(" --out {}", out_dir.display()));
        }
        if let Some(s) = shard {
            again.push_str(&format!(" --shard {s}"));
        }
        say!(
            "raceway: stopped by signal {signal}: {committed} of {} committed in {}; \
             resume with:\n  {again} --resume",
            count(report.total, "case", "cases"),
            out_dir.display()
        );
        return Ok(ExitCode::from(128 + signal as u8));
    }
    emit(&finished_text(&report))?;
    if signal != 0 {
        // The signal came after the last look at it: the run is complete.
        say!(
            "raceway: signal {signal} came as the run finished: the results in {} are complete",
            out_dir.display()
        );
        return Ok(ExitCode::from(128 + signal as u8));
    }
    if report.failed > 0 {
        say!(
            "raceway: {} failed; see status/error in cases.parquet and failures in summary.json",
            count(report.failed, "case", "cases")
        );
        Ok(ExitCode::from(EXIT_CASES_FAILED))
    } else {
        Ok(ExitCode::SUCCESS)
    }
}

/// What a finished `raceway run` prints on stdout: the counts, the time
/// (the whole run's, when resumed) and the files.
fn finished_text(report: &run::RunReport) -> String {
    let ok = report.total - report.failed;
    let whole = match report.earlier {
        (_, 0) => String::new(),
        (earlier_s, n) => format!(
            " (the whole run: {:.2} s over {})",
            earlier_s + report.wall_s,
            count(n + 1, "invocation", "invocations")
        ),
    };
    let mut text = format!(
        "raceway: {} ({ok} ok, {} failed) in {:.2} s{whole}; results:\n",
        count(report.total, "case", "cases"),
        report.failed,
        report.wall_s
    );
    for f in &report.files {
        text.push_str(&format!("  {}\n", f.display()));
    }
    text
}

/// `--threads N`, or every core.
fn thread_count(threads: Option<NonZeroUsize>) -> usize {
    threads.map_or_else(run::default_threads, NonZeroUsize::get)
}

fn calibrate_command(
    file: &std::path::Path,
    out: Option<PathBuf>,
    cross_validate: bool,
    threads: Option<NonZeroUsize>,
) -> Result<ExitCode> {
    let (mut cal, text) = raceway::calibrate::load(file)?;
    if cross_validate && !cal.fit.cross_validate {
        cal = cal.with_cross_validation()?;
    }
    let out_dir = out.unwrap_or_else(|| raceway::calibrate::default_out_dir(&cal));
    let threads = thread_count(threads);
    // The folder is claimed before the search (new, empty or a raceway
    // calibration folder; its lock held to the end): a second calibration
    // or a run into it is refused at once, not after the search.
    let claim =
        raceway::store::ownership::claim(&out_dir, &raceway::store::ownership::CALIBRATION)?;
    let (stop, which) = signals::signals()?;
    let mut cost = String::new();
    if !cal.variants.is_empty() {
        cost.push_str(&format!(
            ", {}",
            count(cal.variants.len(), "variant", "variants")
        ));
    }
    if cal.fit.cross_validate {
        let folds = cal.folds().len();
        cost.push_str(&format!(
            ", leave-one-out: {} of at most {} each",
            count(folds, "refit", "refits"),
            cal.fit.refit_budget(cal.params.len())
        ));
    }
    say!(
        "raceway: calibrating {} ({}{}, {}{cost}, at most {}) on {} -> {}",
        file.display(),
        count(cal.params.len(), "free parameter", "free parameters"),
        if cal.gain.is_some() {
            " + sensor_gain in closed form"
        } else {
            ""
        },
        count(cal.rows.len(), "row", "rows"),
        count(
            raceway::calibrate::evaluation_budget(&cal),
            "evaluation",
            "evaluations"
        ),
        count(threads, "thread", "threads"),
        out_dir.display()
    );
    let outcome = raceway::calibrate::calibrate(
        &cal,
        &raceway::calibrate::CalibrateOptions::new(threads)
            .events(Arc::new(progress::CalibrationBar::default())),
        &stop,
    )?;
    let files = raceway::calibrate::output::write(&claim, &cal, &outcome, &text)?;
    let record = raceway::calibrate::output::calibration_json(&cal, &outcome, &text);
    let mut summary = format!(
        "raceway: objective {:.4e} after {} in {:.1} s ({:.1} evaluations/s)\n",
        record.objective,
        count(record.evaluations, "evaluation", "evaluations"),
        outcome.wall_s,
        record.evaluations_per_s
    );
    if let Some(v) = &record.variant {
        summary.push_str(&format!(
            "  variant {v} (the best of {})\n",
            cal.variants.len()
        ));
    }
    let interval = |low: Option<f64>, high: Option<f64>, word: Option<&str>| match (low, high, word)
    {
        (Some(l), Some(h), _) => format!(
            "  95 % [{}, {}]",
            raceway::sweep::keys::fmt_real(l),
            raceway::sweep::keys::fmt_real(h)
        ),
        (_, _, Some(w)) => format!("  (not determined: {w})"),
        _ => String::new(),
    };
    for p in &record.parameters {
        let note = match p.determined {
            Some(false) if p.interval.as_deref() == Some("determined") || p.interval.is_none() => {
                "  (not determined by the data)".to_string()
            }
            _ => interval(p.interval_low, p.interval_high, p.interval.as_deref()),
        };
        summary.push_str(&format!(
            "  {} = {}{note}\n",
            p.key,
            raceway::sweep::keys::fmt_real(p.value)
        ));
    }
    if let (Some(g), Some(x)) = (
        &record.sensor_gain,
        record.sensor_gain.as_ref().and_then(|g| g.value),
    ) {
        summary.push_str(&format!(
            "  sensor_gain = {} (closed form){}\n",
            raceway::sweep::keys::fmt_real(x),
            interval(g.interval_low, g.interval_high, g.interval.as_deref())
        ));
    }
    let pct = |x: Option<f64>| x.map_or_else(|| "-".to_string(), |x| format!("{x:.1} %"));
    summary.push_str(&format!(
        "  error: fitted {}, held out {}",
        pct(record.mean_abs_error_percent_fitted),
        pct(record.mean_abs_error_percent_holdout)
    ));
    if let Some(loo) = &record.loo {
        summary.push_str(&format!(
            ", leave-one-out {} ({} of {} folds)",
            pct(loo.mean_abs_error_percent),
            loo.folds_done,
            loo.folds_total
        ));
    }
    summary.push('\n');
    if let Some(ranking) = &record.ranking {
        summary.push_str(&format!(
            "  {:<4} {:<16} {:>12} {:>10} {:>10} {:>10}\n",
            "rank", "variant", "objective", "fitted", "held out", "loo"
        ));
        for v in ranking {
            summary.push_str(&format!(
                "  {:<4} {:<16} {:>12.4e} {:>10} {:>10} {:>10}\n",
                v.rank,
                v.variant,
                v.objective,
                pct(v.mean_abs_error_percent_fitted),
                pct(v.mean_abs_error_percent_holdout),
                pct(v.loo_percent)
            ));
        }
    }
    for f in &files {
        summary.push_str(&format!("  {}\n", f.display()));
    }
    emit(&summary)?;
    if outcome.interrupted {
        let signal = which.load(std::sync::atomic::Ordering::Relaxed);
        say!(
            "raceway: stopped by signal {signal}: the best point of {} and the trace are written",
            count(record.evaluations, "evaluation", "evaluations")
        );
        return Ok(ExitCode::from(128 + signal as u8));
    }
    Ok(ExitCode::SUCCESS)
}

/// Prints the JSON Schema of a file format.
fn schema_command(format: SchemaFormat) -> Result<ExitCode> {
    let schema = match format {
        SchemaFormat::Sweep => sweep::schema::sweep_schema(),
        SchemaFormat::Calibration => raceway::calibrate::schema::calibration_schema(),
        SchemaFormat::Summary => raceway::store::summary::Summary::json_schema(),
        SchemaFormat::Manifest => raceway::store::manifest::Manifest::json_schema(),
    };
    emit(&sweep::schema::to_text(&schema))?;
    Ok(ExitCode::SUCCESS)
}

/// Writes the file `raceway init` makes, after checking that it parses.
fn init_command(name: Option<&str>, from: Option<&str>) -> Result<ExitCode> {
    let (text, default_name) = match from {
        Some(f) => {
            let text = sweep::init::copied(sweep::init::shipped(f)?);
            let stem = f.strip_suffix(".toml").unwrap_or(f);
            let stem = stem.rsplit('/').next().unwrap_or(stem);
            (text.to_string(), stem.to_string())
        }
        None => (String::new(), "sweep".to_string()),
    };
    let (path, sweep_name) = sweep::init::target(name.unwrap_or(&default_name));
    let shown = path.display().to_string();
    let text = match (from, name) {
        (None, _) => sweep::init::template(&sweep_name, &shown),
        (Some(_), Some(_)) => sweep::init::renamed(&text, &sweep_name),
        (Some(_), None) => text,
    };
    // A shipped sweep's table (`[cases] file`) goes next to it, unless
    // one is there; removed again if the sweep is not written.
    let mut tables = Vec::new();
    if from.is_some() {
        let folder = path.parent().unwrap_or(Path::new(""));
        for (name, content) in sweep::init::tables_of(&text) {
            let table = folder.join(name);
            if !table.exists() {
                sweep::init::write_new(&table, content)?;
                tables.push(table);
            }
        }
    }
    let written = init_check_and_write(&path, &shown, &text);
    if written.is_err() {
        for table in &tables {
            let _ = std::fs::remove_file(table);
        }
    }
    let mut what = written?;
    for table in &tables {
        what = format!("{what} (and its table {})", table.display());
    }
    emit(&format!("raceway init: wrote {shown}, {what}\n"))?;
    Ok(ExitCode::SUCCESS)
}

/// [`init_command`]'s file `text` checked (it parses) and written to
/// `path` (named `shown`): what it is, in words.
fn init_check_and_write(path: &Path, shown: &str, text: &str) -> Result<String> {
    let what = if text.contains("\n[[measured]]") {
        let cal = raceway::calibrate::file::Calibration::parse(shown, text)?;
        format!(
            "a calibration file ({}); run it with `raceway calibrate {shown}`",
            count(cal.rows.len(), "measured row", "measured rows")
        )
    } else {
        let s = Sweep::parse(shown, text)?;
        format!(
            "a sweep file ({}); list them with `raceway plan {shown}`, run them with `raceway run {shown}`",
            count(s.case_count(), "case", "cases")
        )
    };
    sweep::init::write_new(path, text)?;
    Ok(what)
}

/// Prints a shell's completion script.
fn completions_command(shell: clap_complete::Shell) -> Result<ExitCode> {
    use clap::CommandFactory;
    let mut out = Vec::new();
    clap_complete::generate(shell, &mut Cli::command(), "raceway", &mut out);
    emit(&String::from_utf8_lossy(&out))?;
    Ok(ExitCode::SUCCESS)
}

/// Prints the man page.
fn man_command() -> Result<ExitCode> {
    use clap::CommandFactory;
    let mut out = Vec::new();
    clap_mangen::Man::new(Cli::command())
        .render(&mut out)
        .context("rendering the man page")?;
    emit(&String::from_utf8_lossy(&out))?;
    Ok(ExitCode::SUCCESS)
}

/// Parses the command line, runs the command and returns its exit status
/// (errors are printed to stderr and exit with 2).
pub(crate) fn main() -> ExitCode {
    let cli = Cli::parse();
    raceway::events::set_process_sink(Arc::new(progress::Stderr::default()));
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            say!("error: {}", error_chain(&e));
            ExitCode::from(exit_code(&e))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn a_cause_that_repeats_its_wrapper_is_printed_once() {
        // As the parquet crate reports a full disk: External(io::Error),
        // whose source is the same io::Error.
        #[derive(Debug)]
        struct External(std::io::Error);
        impl std::fmt::Display for External {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "External: {}", self.0)
            }
        }
        impl std::error::Error for External {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let io = std::io::Error::new(std::io::ErrorKind::StorageFull, "No space left on device");
        let e = anyhow::Error::new(External(io)).context("committing finished cases");
        assert_eq!(
            format!("{e:#}"),
            "committing finished cases: External: No space left on device: No space left on device",
            "what {{:#}} prints"
        );
        assert_eq!(
            error_chain(&*e),
            "committing finished cases: External: No space left on device"
        );
        // The same through the library's error, as `main` prints it.
        assert_eq!(
            error_chain(&Error::from(e)),
            "committing finished cases: External: No space left on device"
        );
    }

    /// One error of each variant, with the exit status the CLI gives it.
    fn every_variant() -> Vec<(Error, u8)> {
        use raceway::error::{FileError, FileKind, NotOwned, Problem, Refusal};
        let io = || std::io::Error::from(std::io::ErrorKind::PermissionDenied);
        vec![
            (
                Error::from(FileError::new(
                    FileKind::Sweep,
                    "s.toml",
                    vec![Problem {
                        at: Some((1, 1)),
                        message: "bad".into(),
                    }],
                )),
                2,
            ),
            (
                Error::FolderInUse {
                    dir: "r".into(),
                    pid: Some(1),
                    started: None,
                },
                2,
            ),
            (
                Error::NothingToPlot {
                    dir: "r".into(),
                    failed: 3,
                    selected: false,
                },
                1,
            ),
            (Error::io("reading", "r/summary.json", io()), 2),
            (
                Error::NotOwned {
                    path: "r".into(),
                    refusal: NotOwned::NotAFolder,
                },
                2,
            ),
            (Error::damaged("r/cases.parquet", "changed"), 2),
            (
                Error::refused("r", Refusal::UnfinishedMerge, "unfinished merge"),
                2,
            ),
            (
                Error::OverMemory {
                    needed_bytes: 2,
                    limit_bytes: 1,
                    message: "too big".into(),
                },
                2,
            ),
            (
                Error::TooLong {
                    estimated_wall_s: 2.0,
                    bound_wall_s: 1.0,
                    message: "too long".into(),
                },
                2,
            ),
            (
                Error::invalid_argument("--shard", "--shard 4/4: out of range"),
                2,
            ),
            (Error::from(anyhow::anyhow!("parquet: encoding")), 2),
        ]
    }

    #[test]
    fn each_error_variant_has_its_exit_status() {
        let cases = every_variant();
        for (e, code) in &cases {
            assert_eq!(exit_code(e), *code, "{e:?}");
        }
        // Every variant once (a variant added to `Error` panics in
        // `number` until it is numbered and given its case above).
        let number = |e: &Error| match e {
            Error::InvalidFile(_) => 0,
            Error::FolderInUse { .. } => 1,
            Error::NothingToPlot { .. } => 2,
            Error::Io { .. } => 3,
            Error::NotOwned { .. } => 4,
            Error::Damaged { .. } => 5,
            Error::Refused { .. } => 6,
            Error::OverMemory { .. } => 7,
            Error::TooLong { .. } => 8,
            Error::InvalidArgument { .. } => 9,
            Error::Other(_) => 10,
            _ => panic!("a variant this test does not know: give it its case above"),
        };
        let numbers: Vec<usize> = cases.iter().map(|(e, _)| number(e)).collect();
        assert_eq!(numbers, (0..=10).collect::<Vec<_>>(), "every variant, once");
    }

    #[test]
    fn the_printed_error_is_the_message_and_its_causes() {
        let e = Error::io(
            "reading sweep file",
            "s.toml",
            std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory"),
        );
        assert_eq!(
            error_chain(&e),
            "reading sweep file s.toml: No such file or directory"
        );
        let e = Error::from(anyhow::anyhow!("deep").context("assembling"));
        assert_eq!(error_chain(&e), "assembling: deep");
    }

    #[test]
    fn embedded_sweep_is_the_paper_speed_series() {
        let s = Sweep::parse(EMBEDDED_NAME, EMBEDDED_SWEEP).unwrap();
        assert_eq!(s.name(), "paper-speed");
        assert_eq!(s.case_count(), 4);
        assert_eq!(
            s.axes()[0].values,
            [300.0, 600.0, 900.0, 1200.0]
                .map(raceway::sweep::keys::Value::Real)
                .to_vec()
        );
    }

    #[test]
    fn shipped_sweeps_are_valid() {
        for (file, text, cases) in [
            (
                "paper-defect.toml",
                include_str!("../../../sweeps/paper-defect.toml"),
                4,
            ),
            (
                "doe-example.toml",
                include_str!("../../../sweeps/doe-example.toml"),
                36,
            ),
            (
                "doe-lhs.toml",
                include_str!("../../../sweeps/doe-lhs.toml"),
                16,
            ),
            (
                "sensitivity-example.toml",
                include_str!("../../../sweeps/sensitivity-example.toml"),
                1792,
            ),
        ] {
            let s = Sweep::parse(file, text).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.case_count(), cases, "{file}");
        }
    }
}
