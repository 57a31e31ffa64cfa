//! What is read from a results folder.

pub mod diff;
pub mod plot;
pub mod report;
