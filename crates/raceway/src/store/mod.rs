//! The results folder on disk.

pub mod merge;
pub mod output;
pub mod results;
pub mod resume;
pub mod summary;
