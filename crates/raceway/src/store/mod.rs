//! The results folder on disk.

pub mod assemble;
pub mod manifest;
pub mod merge;
pub mod output;
pub mod parts;
pub mod read;
pub mod results;
pub mod summary;
