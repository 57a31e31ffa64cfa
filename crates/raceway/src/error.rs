//! [`Error`]: what the library's entry points fail with, as data.
//!
//! Every public entry point ([`crate::sweep::load`], [`crate::run::run`],
//! [`crate::store::read`], [`crate::analysis::diff::diff`], …) returns
//! [`Result`]. A caller tells the conditions apart by the variant (the
//! folder in use, an invalid file with its problems, nothing to plot, …)
//! and reads their fields; the `Display` text is the message raceway's
//! command line prints (each source appended after ": ", as
//! `std::error::Error::source` chains it).
//!
//! A leaf: it imports nothing of the crate (the stages import it).

use std::fmt;
use std::path::PathBuf;

/// The library's result: [`Error`] unless said otherwise.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Why an entry point of the library failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A sweep or calibration file is invalid: every problem with its
    /// place (nothing was run).
    #[error(transparent)]
    InvalidFile(#[from] FileError),
    /// Another process holds the folder's lock (`store::lock`): one
    /// command at a time writes a folder.
    #[error(
        "{} is in use by raceway ({}): one command at a time writes a results folder; \
         wait for it to finish or stop it, or use --out DIR for another folder (nothing was changed)",
        dir.display(),
        Holder(*pid, started.as_deref())
    )]
    FolderInUse {
        /// The folder.
        dir: PathBuf,
        /// The holder's process id, when its lock file says it.
        pid: Option<u32>,
        /// When the holder took the lock (RFC 3339), when its lock file
        /// says it.
        started: Option<String>,
    },
    /// `plot` of a folder (or a selection) where no case finished ok:
    /// every chart would be blank, so nothing was drawn.
    #[error(
        "no {}case in {} finished ok ({failed} failed): nothing to plot; see the failures in {}",
        if *selected { "selected " } else { "" },
        dir.display(),
        dir.join("summary.json").display()
    )]
    NothingToPlot {
        /// The results folder.
        dir: PathBuf,
        /// Cases (selected) that failed: all of them.
        failed: usize,
        /// Whether `--case` or `--where` chose the cases.
        selected: bool,
    },
    /// An I/O operation on a file or folder failed.
    #[error("{action} {}", path.display())]
    Io {
        /// What was being done: "reading sweep file", "creating", …
        action: String,
        /// The file or folder it was done to.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A folder (or file) raceway may not write into or over
    /// (`store::ownership`, the report's file): a file, or a folder of
    /// something else.
    #[error("{}", refusal.message(path))]
    NotOwned {
        /// The folder, or the file.
        path: PathBuf,
        /// What is wrong with it.
        refusal: NotOwned,
    },
    /// A file of a finished folder that is missing, damaged, of another
    /// sweep or changed since it was written (`store::integrity`, a
    /// calibration's set of files).
    #[error("{message}")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What is wrong, and the fix.
        message: String,
    },
    /// A command refused to touch a folder in the state it is in: a
    /// resume or a merge that does not fit (another sweep, an unfinished
    /// merge, nothing to resume, …).
    #[error("{message}")]
    Refused {
        /// The folder.
        dir: PathBuf,
        /// Why, as data.
        reason: Refusal,
        /// The whole message, with the fix.
        message: String,
    },
    /// A run refused by its peak-memory estimate (`run::memory`).
    #[error("{message}")]
    OverMemory {
        /// The estimated peak, bytes.
        needed_bytes: u64,
        /// The limit it exceeds, bytes.
        limit_bytes: u64,
        /// The whole message, with what would bring the run under.
        message: String,
    },
    /// A run refused by its run-time estimate (`run::time`), without
    /// `allow_long`.
    #[error("{message}")]
    TooLong {
        /// The estimated wall time, s.
        estimated_wall_s: f64,
        /// The bound it exceeds, s.
        bound_wall_s: f64,
        /// The whole message, with what makes the run long.
        message: String,
    },
    /// An invalid argument: a shard spec, a size, a tolerance, a key.
    #[error("{message}")]
    InvalidArgument {
        /// The argument as the command line names it: "--shard", "--max-memory".
        argument: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// Any other failure, deep inside (Parquet encoding, a table that does
    /// not read, …): its message and causes, for people; nothing a caller
    /// is expected to branch on.
    #[error(transparent)]
    Other(#[from] anyhow::Error),
}

/// "pid N, started T", or "another process" when the lock file said nothing.
struct Holder<'a>(Option<u32>, Option<&'a str>);

impl fmt::Display for Holder<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.0, self.1) {
            (Some(pid), Some(started)) => write!(f, "pid {pid}, started {started}"),
            (Some(pid), None) => write!(f, "pid {pid}"),
            _ => f.write_str("another process"),
        }
    }
}

impl Error {
    /// An [`Error::Io`]: `action` ("reading sweep file") on `path` failed.
    pub fn io(
        action: impl Into<String>,
        path: impl Into<PathBuf>,
        source: std::io::Error,
    ) -> Error {
        Error::Io {
            action: action.into(),
            path: path.into(),
            source,
        }
    }

    /// An [`Error::InvalidArgument`] of `argument` saying `message`.
    pub fn invalid_argument(argument: impl Into<String>, message: impl Into<String>) -> Error {
        Error::InvalidArgument {
            argument: argument.into(),
            message: message.into(),
        }
    }

    /// An [`Error::Refused`] of `dir` for `reason`, saying `message`.
    pub fn refused(dir: impl Into<PathBuf>, reason: Refusal, message: impl Into<String>) -> Error {
        Error::Refused {
            dir: dir.into(),
            reason,
            message: message.into(),
        }
    }

    /// This error with `context` before its message ("context: message"):
    /// the variant kept where it carries its words ([`Error::Damaged`],
    /// [`Error::Refused`], [`Error::Io`]), any other wrapped in
    /// [`Error::Other`] with the same text.
    pub fn in_context(self, context: impl fmt::Display) -> Error {
        match self {
            Error::Damaged { path, message } => Error::Damaged {
                path,
                message: format!("{context}: {message}"),
            },
            Error::Refused {
                dir,
                reason,
                message,
            } => Error::Refused {
                dir,
                reason,
                message: format!("{context}: {message}"),
            },
            Error::Io {
                action,
                path,
                source,
            } => Error::Io {
                action: format!("{context}: {action}"),
                path,
                source,
            },
            Error::Other(e) => Error::Other(e.context(context.to_string())),
            other => Error::Other(anyhow::Error::new(other).context(context.to_string())),
        }
    }

    /// An [`Error::Damaged`] of `path`, saying `message`.
    pub fn damaged(path: impl Into<PathBuf>, message: impl Into<String>) -> Error {
        Error::Damaged {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// Why a folder is not raceway's to write ([`Error::NotOwned`]).
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum NotOwned {
    /// The path is a file, not a folder.
    NotAFolder,
    /// The folder holds entries and no marker of the kind of folder the
    /// command writes.
    NotEmpty {
        /// The kind the command writes: "a raceway results folder".
        kind: &'static str,
        /// A few of its entries and how many more: "a.txt, parts/ and 3 more".
        entries: String,
    },
    /// A file was to be written (the report's `--out`) where a folder is.
    NotAFile {
        /// The file name it could take instead: "DIR/report.html".
        example: PathBuf,
    },
    /// A file that is not a report raceway wrote is where the report was
    /// to be written.
    NotRacewaysReport,
}

impl NotOwned {
    /// The message of [`Error::NotOwned`] for `dir` (a folder or a file).
    fn message(&self, dir: &std::path::Path) -> String {
        match self {
            NotOwned::NotAFolder => format!(
                "{} is a file, not a folder: give another --out (nothing was changed)",
                dir.display()
            ),
            NotOwned::NotEmpty { kind, entries } => format!(
                "{} is not empty and is not {kind} (it holds {entries}): raceway writes only into \
                 a new or empty folder, or one it wrote; give another --out (nothing was changed)",
                dir.display()
            ),
            NotOwned::NotAFile { example } => format!(
                "{} is a folder: --out takes the report's file name, e.g. {} (nothing was changed)",
                dir.display(),
                example.display()
            ),
            NotOwned::NotRacewaysReport => format!(
                "{} exists and is not a report raceway wrote: raceway does not overwrite a file it \
                 did not write; give another --out or move that file (nothing was changed)",
                dir.display()
            ),
        }
    }
}

/// Why a command refused a folder ([`Error::Refused`]).
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Refusal {
    /// The folder holds a finished run of another sweep.
    FinishedRunDiffers {
        /// What differs, one line each.
        differences: Vec<String>,
    },
    /// The folder holds a partial run this command cannot resume.
    PartialRunDiffers {
        /// What differs, one line each.
        differences: Vec<String>,
    },
    /// The folder holds results the command does not overwrite (without
    /// `--force`).
    EarlierResults,
    /// `--resume` of a folder with nothing to resume (no partial run, or
    /// the run is finished).
    NothingToResume,
    /// The folder holds a merge that was stopped before it finished.
    UnfinishedMerge,
    /// A reader of a folder whose run is not finished (running, stopped).
    UnfinishedRun,
    /// Folders that cannot be merged into one (other sweeps, overlapping
    /// or missing shards, the output among the inputs, …).
    CannotMerge,
    /// `sensitivity` of a folder that is not a Saltelli or Morris design
    /// this raceway generates (a grid, other points, grid axes besides the
    /// design, values of another design generator).
    NotADesign,
    /// A calibration folder whose files were not all written.
    IncompleteCalibration,
}

/// Which file format a file is: the words of its messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FileKind {
    /// A sweep file (`raceway plan`, `raceway run`).
    Sweep,
    /// A calibration file (`raceway calibrate`).
    Calibration,
}

impl FileKind {
    /// "sweep", "calibration".
    pub fn word(self) -> &'static str {
        match self {
            FileKind::Sweep => "sweep",
            FileKind::Calibration => "calibration",
        }
    }
}

/// One problem in a sweep or calibration file.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// 1-based line and column, when known.
    pub at: Option<(usize, usize)>,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// Everything wrong with a sweep or calibration file.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct FileError {
    /// Which format the file was read as.
    pub kind: FileKind,
    /// The file, as named to the user.
    pub file: String,
    /// The problems, in file order where possible.
    pub problems: Vec<Problem>,
}

impl FileError {
    /// The problems `problems` of the `kind` file `file`.
    pub fn new(kind: FileKind, file: impl Into<String>, problems: Vec<Problem>) -> FileError {
        FileError {
            kind,
            file: file.into(),
            problems,
        }
    }
}

/// "invalid {kind} file F (n problems); nothing was run", then each problem
/// on its own line as `F:line:col: message`.
impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.problems.len();
        let file = &self.file;
        write!(
            f,
            "invalid {} file {file} ({n} problem{}); nothing was run",
            self.kind.word(),
            if n == 1 { "" } else { "s" }
        )?;
        for p in &self.problems {
            match p.at {
                Some((line, col)) => write!(f, "\n  {file}:{line}:{col}: {}", p.message)?,
                None => write!(f, "\n  {file}: {}", p.message)?,
            }
        }
        Ok(())
    }
}

impl std::error::Error for FileError {}

/// The error and its causes joined by ": ", as `{:#}` does: the text the
/// command line prints after `error: ` (and the Python package's exception
/// message). A cause
/// that only repeats the end of the message before it is left out (the
/// parquet crate wraps an I/O error as "External: No space left on device
/// (os error 28)" and keeps it as its source, which `{:#}` prints twice).
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = String::new();
    let mut next = Some(e);
    while let Some(cause) = next {
        next = cause.source();
        let text = cause.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.ends_with(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_error_lists_each_problem_with_its_place() {
        let e = FileError::new(
            FileKind::Calibration,
            "c.toml",
            vec![
                Problem {
                    at: Some((3, 1)),
                    message: "x".into(),
                },
                Problem {
                    at: None,
                    message: "y".into(),
                },
            ],
        );
        assert_eq!(
            e.to_string(),
            "invalid calibration file c.toml (2 problems); nothing was run\n  c.toml:3:1: x\n  c.toml: y"
        );
        let one = FileError::new(FileKind::Sweep, "s.toml", vec![e.problems[1].clone()]);
        assert_eq!(
            Error::from(one).to_string(),
            "invalid sweep file s.toml (1 problem); nothing was run\n  s.toml: y"
        );
    }

    #[test]
    fn the_folder_in_use_names_its_holder() {
        let e = |pid, started: Option<&str>| {
            Error::FolderInUse {
                dir: "r".into(),
                pid,
                started: started.map(String::from),
            }
            .to_string()
        };
        assert!(
            e(Some(12), Some("2026-01-01T00:00:00Z"))
                .starts_with("r is in use by raceway (pid 12, started 2026-01-01T00:00:00Z): ")
        );
        assert!(e(None, None).starts_with("r is in use by raceway (another process): "));
    }

    #[test]
    fn an_io_error_names_the_action_and_path_and_keeps_its_source() {
        use std::error::Error as _;
        let e = Error::io(
            "reading sweep file",
            "s.toml",
            std::io::Error::from(std::io::ErrorKind::NotFound),
        );
        assert_eq!(e.to_string(), "reading sweep file s.toml");
        assert!(e.source().is_some());
    }
}
