//! `raceway plot`: the figures of a results folder ([`crate::analysis::figures`]),
//! for every selected case and the sweep, written as PNG or SVG files.

use std::path::{Path, PathBuf};

use anyhow::Result;

use crate::analysis::figures::{
    DEFAULT_FEATURES, SweepLayout, bifurcation_figure, envelope_figure, spectrum_figure,
    sweep_figure, waveform_figure,
};
use crate::analysis::render::{FIGURE_SIZE, Figure, Format, render_png, render_svg};
use crate::error::Error;
use crate::store::folder::{
    CaseSpectrum, Results, Waveforms, read_sections, read_spectra, read_waveforms,
};
use crate::store::manifest::Manifest;
use crate::store::ownership::{self, PlotsRecord};

/// What `raceway plot` was asked for.
#[derive(Clone, Debug)]
pub struct PlotOptions {
    /// Results folder.
    pub dir: PathBuf,
    /// `--case`.
    pub case: Option<usize>,
    /// `--where`.
    pub filter: Option<String>,
    /// PNG or SVG.
    pub format: Format,
    /// Linear amplitude axes for the spectra (default log).
    pub linear: bool,
    /// Sweep chart x axis.
    pub x: Option<String>,
    /// Sweep chart line grouping.
    pub by: Option<String>,
    /// Features to chart.
    pub features: Vec<String>,
    /// Output folder (default DIR/plots).
    pub out: Option<PathBuf>,
}

/// The folder figures go to, with the record of what raceway wrote there.
struct Target {
    dir: PathBuf,
    record: PlotsRecord,
}

fn save(
    target: &mut Target,
    name: &str,
    fig: &Figure,
    format: Format,
    files: &mut Vec<PathBuf>,
) -> Result<()> {
    use std::io::Write;
    let file_name = format!("{name}.{}", format.ext());
    let dir = target.dir.as_path();
    target.record.add(dir, &file_name)?;
    let bytes = match format {
        Format::Png => render_png(fig, FIGURE_SIZE)?,
        Format::Svg => render_svg(fig, FIGURE_SIZE)?.into_bytes(),
    };
    // Written under a temporary name, synced and renamed, like the results.
    files.push(crate::store::output::write_durably(dir, &file_name, |f| {
        Ok(f.write_all(&bytes)?)
    })?);
    Ok(())
}

/// Refuses a folder that lacks a long table (`spectra.parquet`,
/// `waveforms.parquet`, `poincare.parquet`) its own sweep asked for (in
/// the sweep text of its manifest): the folder is damaged or incomplete,
/// and its figures would be silently missing. A table the sweep did not
/// ask for is no error (the notes say `spectra = false`).
pub(crate) fn check_long_tables(dir: &Path) -> crate::error::Result<()> {
    use crate::store::output::LongTable;
    let Some(m) = crate::store::manifest::Manifest::read(dir)? else {
        return Ok(());
    };
    let Ok(sweep) = crate::sweep::Sweep::parse_structure(&m.sweep_file, &m.sweep_text) else {
        return Ok(());
    };
    for t in LongTable::ALL {
        if t.enabled(&sweep) && !dir.join(t.file()).exists() {
            return Err(Error::damaged(
                dir.join(t.file()),
                format!(
                    "{} has no {}, but its sweep ({}) has `{} = true` in [output]: the results \
                 folder is damaged or incomplete (the file was deleted, or not copied with the \
                 others). To fix it, restore {} from a copy of the folder, or run the sweep \
                 again: `raceway run {} --out {} --force`",
                    dir.display(),
                    t.file(),
                    m.sweep_file,
                    t.name(),
                    t.file(),
                    m.sweep_file,
                    dir.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Writes the figures; returns the files written and notes on what was not
/// drawn (e.g. no spectra in the results).
pub fn plot(opts: &PlotOptions) -> crate::error::Result<(Vec<PathBuf>, Vec<String>)> {
    let results = Results::read(&opts.dir)?;
    check_long_tables(&opts.dir)?;
    let out = opts.out.clone().unwrap_or_else(|| opts.dir.join("plots"));
    let selected = opts.case.is_some() || opts.filter.is_some();
    let rows = results.select(opts.case, opts.filter.as_deref())?;
    if !rows.is_empty() && rows.iter().all(|&row| !results.ok(row)) {
        return Err(Error::NothingToPlot {
            dir: opts.dir.clone(),
            failed: rows.len(),
            selected,
        });
    }
    // New, empty, or raceway's figures folder (its plots.json, or the
    // plots/ of a results folder); a folder of another run's figures has
    // those removed first (the record names them), and it is said.
    let _claim = ownership::claim(&out, &ownership::PLOTS)?;
    let run_id = Manifest::read(&opts.dir)
        .ok()
        .flatten()
        .and_then(|m| m.run_id);
    let (record, removed) = PlotsRecord::open(&out, run_id.as_deref())?;
    let mut notes = Vec::new();
    if !removed.is_empty() {
        notes.push(format!(
            "{} held the figures of another run ({} removed, as its plots.json named them)",
            out.display(),
            crate::text::count(removed.len(), "figure", "figures")
        ));
    }
    let out = &mut Target { dir: out, record };
    let mut files = Vec::new();

    let spectra = read_spectra(&opts.dir)?;
    let waveforms = read_waveforms(&opts.dir)?;
    match &spectra {
        None if selected => {
            return Err(Error::damaged(
                opts.dir.join("spectra.parquet"),
                format!(
                    "{} has no spectra.parquet: run the sweep with `spectra = true` in [output]",
                    opts.dir.display()
                ),
            ));
        }
        None => notes.push(
            "no spectra.parquet (the sweep has `spectra = false` in [output]): no case spectra"
                .into(),
        ),
        Some(_) => {}
    }
    for &row in &rows {
        case_figures(
            opts,
            &results,
            row,
            (&spectra, &waveforms),
            out,
            &mut files,
            &mut notes,
        )?;
    }
    if waveforms.is_none() {
        notes.push("no waveforms.parquet (output.waveforms = false): no time waveforms".into());
    }

    // Sweep charts: only for the whole sweep (no selection), or when asked
    // for through --x.
    if !selected || opts.x.is_some() {
        sweep_charts(opts, &results, out, &mut files, &mut notes)?;
    }
    Ok((files, notes))
}

/// The spectra and waveforms of the folder, by case id (None: not written).
type CaseTables<'t> = (
    &'t Option<std::collections::HashMap<usize, CaseSpectrum>>,
    &'t Option<Waveforms>,
);

/// Row `row`'s figures (spectrum, envelope, waveform: those its tables
/// hold), saved to `out`; a failed case gets a note instead.
fn case_figures(
    opts: &PlotOptions,
    results: &Results,
    row: usize,
    (spectra, waveforms): CaseTables<'_>,
    out: &mut Target,
    files: &mut Vec<PathBuf>,
    notes: &mut Vec<String>,
) -> crate::error::Result<()> {
    let log = !opts.linear;
    let id = results.ids[row];
    if !results.ok(row) {
        notes.push(format!("case {id} failed: no figures"));
        return Ok(());
    }
    if let Some(s) = spectra.as_ref().and_then(|m| m.get(&id)) {
        save(
            out,
            &format!("case-{id}-spectrum"),
            &spectrum_figure(results, row, s, log),
            opts.format,
            files,
        )?;
        save(
            out,
            &format!("case-{id}-envelope"),
            &envelope_figure(results, row, s, log),
            opts.format,
            files,
        )?;
    }
    if let Some((t, a)) = waveforms.as_ref().and_then(|m| m.get(&id)) {
        save(
            out,
            &format!("case-{id}-waveform"),
            &waveform_figure(results, row, t, a),
            opts.format,
            files,
        )?;
    }
    Ok(())
}

/// The sweep charts of `opts.features` against the chosen parameter, and
/// the bifurcation diagram, saved to `out` (a note when nothing varies).
fn sweep_charts(
    opts: &PlotOptions,
    results: &Results,
    out: &mut Target,
    files: &mut Vec<PathBuf>,
    notes: &mut Vec<String>,
) -> crate::error::Result<()> {
    match SweepLayout::choose(results, opts.x.as_deref(), opts.by.as_deref())? {
        None => notes.push("no parameter varies: no sweep charts".into()),
        Some(layout) => {
            let features: Vec<String> = if opts.features.is_empty() {
                DEFAULT_FEATURES.iter().map(|s| s.to_string()).collect()
            } else {
                opts.features.clone()
            };
            for f in &features {
                let fig = sweep_figure(results, &layout, f)?;
                save(out, &format!("sweep-{f}"), &fig, opts.format, files)?;
            }
            match read_sections(&opts.dir)? {
                Some(sections) => {
                    let fig = bifurcation_figure(results, &layout, &sections);
                    save(out, "bifurcation", &fig, opts.format, files)?;
                }
                None => notes.push(
                    "no poincare.parquet (output.poincare = false): no bifurcation diagram".into(),
                ),
            }
        }
    }
    Ok(())
}
