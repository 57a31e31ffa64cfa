//! raceway's end-to-end tests, one binary (arrow and parquet linked once):
//! a module per area. Most drive the built binary (`CARGO_BIN_EXE_raceway`);
//! `library` calls the library directly.

mod analyst;
mod big_sweeps;
mod calibrate;
mod campaign;
mod cases;
mod cli;
mod common;
mod diff;
mod events;
mod figures;
mod inert_depth;
mod input_gaps;
mod library;
mod realistic;
mod resume;
mod schema;
mod sensitivity;
mod shards;
