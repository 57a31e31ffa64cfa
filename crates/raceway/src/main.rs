//! `raceway`: batch parameter sweeps of the ball-bearing vibration model.
//! The binary is the library's command line ([`raceway::cli`]).

use std::process::ExitCode;

fn main() -> ExitCode {
    raceway::cli::main()
}
