//! `raceway`: batch parameter sweeps of the ball-bearing vibration model.
//! The binary is the command line ([`cli`]) over the `raceway` library: it
//! owns clap, the completions and the man page, stderr (the library's
//! events worded, the progress bar) and the signal handlers.

use std::process::ExitCode;

/// `eprintln!` that never panics: a closed stderr (a log pipe that died,
/// `raceway run … 2>&1 | head`) must not stop a run or lose its results.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

mod cli;

fn main() -> ExitCode {
    cli::main()
}
