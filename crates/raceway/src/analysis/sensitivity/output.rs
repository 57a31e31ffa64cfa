//! The files of `raceway sensitivity`: `sensitivity.json` (everything),
//! `sensitivity.parquet` (one row per index: feature, parameter,
//! parameter_2, kind, value, ci_low, ci_high) and one bar chart per feature,
//! `plots/sensitivity-<feature>.png` (first-order and total indices with
//! their intervals; μ* and σ for a Morris design). Each file is written
//! under a temporary name, fsync'd and renamed into place.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use arrow::array::{ArrayRef, Float64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};

use crate::analysis::render::{BarChart, BarGroup, FIGURE_SIZE, render_bars_png};
use crate::analysis::sensitivity::{FeatureIndices, Sensitivity};
use crate::store::{output, ownership};
use crate::sweep::Sweep;

/// The JSON file's name.
pub const JSON_FILE: &str = "sensitivity.json";
/// The Parquet file's name.
pub const PARQUET_FILE: &str = "sensitivity.parquet";

/// `sensitivity.parquet`'s rows.
pub fn batch(s: &Sensitivity) -> Result<RecordBatch> {
    let rows: Vec<(&str, &super::IndexRow)> = s
        .features
        .iter()
        .flat_map(|f| f.indices.iter().map(move |r| (f.feature.as_str(), r)))
        .collect();
    let fields = vec![
        Field::new("feature", DataType::Utf8, false),
        Field::new("parameter", DataType::Utf8, false),
        Field::new("parameter_2", DataType::Utf8, true),
        Field::new("kind", DataType::Utf8, false),
        Field::new("value", DataType::Float64, true),
        Field::new("ci_low", DataType::Float64, true),
        Field::new("ci_high", DataType::Float64, true),
    ];
    let columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(rows.iter().map(|(f, _)| *f))),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|(_, r)| r.parameter.as_str()),
        )),
        Arc::new(StringArray::from_iter(
            rows.iter().map(|(_, r)| r.parameter_2.as_deref()),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|(_, r)| r.kind.as_str()),
        )),
        Arc::new(Float64Array::from_iter(rows.iter().map(|(_, r)| r.value))),
        Arc::new(Float64Array::from_iter(rows.iter().map(|(_, r)| r.ci_low))),
        Arc::new(Float64Array::from_iter(rows.iter().map(|(_, r)| r.ci_high))),
    ];
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
        .context("building the sensitivity table")
}

/// The bar chart of one feature: S1 and ST (Saltelli) or μ* and σ
/// (Morris) per parameter, with the bootstrap intervals.
pub fn chart(s: &Sensitivity, f: &FeatureIndices) -> BarChart {
    let (kinds, labels, y_label): (&[&str], &[&str], String) = if s.method == "morris" {
        (
            &["mu_star", "sigma"],
            &["μ* (mean |elementary effect|)", "σ"],
            format!(
                "elementary effect ({} per unit range)",
                if f.unit.is_empty() { "1" } else { &f.unit }
            ),
        )
    } else {
        (
            &["S1", "ST"],
            &["first order S1", "total ST"],
            "Sobol index".to_string(),
        )
    };
    let groups = kinds
        .iter()
        .zip(labels)
        .map(|(kind, label)| BarGroup {
            label: format!(
                "{label}{}",
                if s.bootstrap > 0 {
                    format!(" ({:.0} % interval)", 100.0 * s.confidence)
                } else {
                    String::new()
                }
            ),
            bars: s
                .parameters
                .iter()
                .map(|p| {
                    let r = f
                        .indices
                        .iter()
                        .find(|r| &r.parameter == p && r.kind == *kind)?;
                    Some((r.value?, r.ci_low.zip(r.ci_high)))
                })
                .collect(),
        })
        .collect();
    BarChart {
        title: format!(
            "{}: {} sensitivity of {} ({} of {} {} used)",
            s.sweep_name,
            s.method,
            f.feature,
            f.groups_used,
            s.groups,
            if s.method == "morris" {
                "trajectories"
            } else {
                "base points"
            }
        ),
        y_label,
        categories: s.parameters.clone(),
        groups,
    }
}

/// A figure's file name.
pub fn figure_name(feature: &str) -> String {
    format!("sensitivity-{feature}.png")
}

/// A folder `raceway sensitivity --out` may write into: a results folder,
/// or one that holds a sensitivity.json of raceway's.
pub const SENSITIVITY_FOLDER: ownership::FolderKind = ownership::FolderKind {
    what: "a raceway results or sensitivity folder",
    is_ours: |dir| ownership::is_results_folder(dir) || matches!(read(dir), Ok(Some(_))),
};

/// Writes the files to `dir` (figures to `dir/plots`, recorded in its
/// `plots.json`: figures there of another run are removed first, and said);
/// returns them.
pub fn write(dir: &Path, sweep: &Sweep, s: &Sensitivity) -> crate::error::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    files.push(output::write_durably(dir, JSON_FILE, |f| {
        output::write_json(f, s, output::JsonLayout::Pretty)
    })?);
    files.push(output::write_parquet_batch(
        dir,
        PARQUET_FILE,
        &batch(s)?,
        output::properties(sweep, "sensitivity", 65_536)?,
    )?);
    output::sync_dir(dir)?;
    let plots = dir.join(ownership::PLOTS_DIR);
    ownership::check(&plots, &ownership::PLOTS)?;
    std::fs::create_dir_all(&plots).with_context(|| format!("creating {}", plots.display()))?;
    let (mut record, removed) = ownership::PlotsRecord::open(&plots, s.run_id.as_deref())?;
    if !removed.is_empty() {
        crate::events::ProcessSink::note(crate::events::Note::EarlierFiguresRemoved {
            figures: removed.len(),
            plots_dir: &plots,
        });
    }
    for f in s.features.iter().filter(|f| f.note.is_none()) {
        record.add(&plots, &figure_name(&f.feature))?;
        let png = render_bars_png(&chart(s, f), FIGURE_SIZE)?;
        files.push(output::write_durably(
            &plots,
            &figure_name(&f.feature),
            |out| {
                out.write_all(&png)?;
                Ok(())
            },
        )?);
    }
    output::sync_dir(&plots)?;
    Ok(files)
}

/// Reads `dir/sensitivity.json` (None when absent).
pub fn read(dir: &Path) -> Result<Option<Sensitivity>> {
    crate::store::output::read_json_if_exists(&dir.join(JSON_FILE), "sensitivity.json")
}
