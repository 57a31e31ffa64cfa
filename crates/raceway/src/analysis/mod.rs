//! What is read from a results folder.

pub mod diff;
pub mod figures;
pub mod plot;
pub mod render;
pub mod report;
