//! What is made of a finished results folder: comparison with another one
//! ([`diff`]; its report for CI pages: [`ci`]), figures ([`figures`] as data, [`render`] to PNG/SVG, [`plot`]
//! to files) and the self-contained HTML [`report`]; and the report of a
//! calibration folder ([`calibration_report`], from its JSON and figure);
//! global sensitivity indices of a Saltelli or Morris design
//! ([`sensitivity`]).
//!
//! Imports: [`crate::store`] (to read the folder), [`crate::sweep`] (key
//! names and units), [`crate::events`] (its notes) and [`crate::text`];
//! never [`crate::run`] (nor the command line).

pub mod calibration_report;
pub mod ci;
pub mod diff;
pub mod figures;
pub mod plot;
pub mod render;
pub mod report;
pub mod sensitivity;
