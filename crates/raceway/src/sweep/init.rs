//! `raceway init`: a sweep file to start from, generated from the key table
//! (every key at its default, commented out, with its unit, range and
//! meaning; `speed_rpm`, which has no default, set so that the file runs as
//! it is), or a copy of a shipped sweep (compiled in), written only where
//! no file is.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::sweep::keys::{self, KEYS, Section, Value};
use crate::sweep::schema::{OUTPUT, SAMPLE_SETTINGS, describe};
use crate::text::closest;

/// The files of `sweeps/`, compiled in (`raceway init --from NAME`).
pub const SHIPPED: &[(&str, &str)] = &[
    (
        "doe-example",
        include_str!("../../../../sweeps/doe-example.toml"),
    ),
    ("doe-lhs", include_str!("../../../../sweeps/doe-lhs.toml")),
    ("faults", include_str!("../../../../sweeps/faults.toml")),
    (
        "paper-calibration",
        include_str!("../../../../sweeps/paper-calibration.toml"),
    ),
    (
        "paper-calibration-speed",
        include_str!("../../../../sweeps/paper-calibration-speed.toml"),
    ),
    (
        "paper-defect",
        include_str!("../../../../sweeps/paper-defect.toml"),
    ),
    (
        "paper-speed",
        include_str!("../../../../sweeps/paper-speed.toml"),
    ),
    (
        "realistic",
        include_str!("../../../../sweeps/realistic.toml"),
    ),
    (
        "rig-conditions",
        include_str!("../../../../sweeps/rig-conditions.toml"),
    ),
    (
        "rig-pedestal",
        include_str!("../../../../sweeps/rig-pedestal.toml"),
    ),
    (
        "sensitivity-example",
        include_str!("../../../../sweeps/sensitivity-example.toml"),
    ),
];

/// The tables of `sweeps/` that shipped sweeps read (`[cases] file`),
/// compiled in: `raceway init --from` writes them next to the sweep.
pub const SHIPPED_TABLES: &[(&str, &str)] = &[(
    "rig-conditions.csv",
    include_str!("../../../../sweeps/rig-conditions.csv"),
)];

/// The shipped tables (name, content) that the sweep `text` reads.
pub fn tables_of(text: &str) -> Vec<(&'static str, &'static str)> {
    SHIPPED_TABLES
        .iter()
        .filter(|(name, _)| text.contains(&format!("file = \"{name}\"")))
        .copied()
        .collect()
}

/// The shipped file named `name` (with or without `.toml`), or an error
/// that lists them.
pub fn shipped(name: &str) -> Result<&'static str> {
    let stem = name.strip_suffix(".toml").unwrap_or(name);
    let stem = stem.strip_prefix("sweeps/").unwrap_or(stem);
    if let Some((_, text)) = SHIPPED.iter().find(|(n, _)| *n == stem) {
        return Ok(text);
    }
    let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
    let hint = closest(stem, names.iter().copied())
        .map_or(String::new(), |c| format!("did you mean `{c}`? "));
    Err(Error::invalid_argument(
        "--from",
        format!(
            "no shipped sweep `{name}`: {hint}the shipped ones are {}",
            names.join(", ")
        ),
    ))
}

/// A shipped file as `raceway init --from` writes it: without its
/// `#:schema` line, which names the schema next to the shipped file.
pub fn copied(text: &str) -> &str {
    match text.split_once('\n') {
        Some((first, rest)) if first.starts_with("#:schema") => rest,
        _ => text,
    }
}

/// The file `raceway init NAME` writes and the sweep name in it: `NAME`
/// ending in `.toml` is the file (its stem the name), else `NAME.toml`.
pub fn target(name: &str) -> (PathBuf, String) {
    let path = if name.ends_with(".toml") {
        PathBuf::from(name)
    } else {
        PathBuf::from(format!("{name}.toml"))
    };
    let stem = path
        .file_stem()
        .map_or(name.to_string(), |s| s.to_string_lossy().into_owned());
    (path, stem)
}

/// `text` with its top-level `name = "..."` line set to `name`.
pub fn renamed(text: &str, name: &str) -> String {
    let mut done = false;
    let mut out = String::with_capacity(text.len() + name.len());
    for line in text.split_inclusive('\n') {
        let key = line.split('=').next().unwrap_or("").trim();
        if !done && key == "name" && !line.trim_start().starts_with('#') {
            out.push_str(&format!("name = \"{name}\"\n"));
            done = true;
        } else {
            if line.trim_start().starts_with('[') {
                // Past the top level: the name is set above any table.
                done = true;
            }
            out.push_str(line);
        }
    }
    out
}

/// One commented line per key of `section`, at its default.
fn key_lines(out: &mut String, section: Section, defaults: &[Value]) {
    for (key, default) in KEYS.iter().zip(defaults) {
        if key.section != section {
            continue;
        }
        out.push_str(&format!("# {}\n", describe(key, default)));
        match (key.name, default) {
            ("speed_rpm", _) => out.push_str("speed_rpm = 600\n"),
            (_, Value::Absent) => out.push_str(&format!("# {} =\n", key.name)),
            (_, v) => out.push_str(&format!("# {} = {v}\n", key.name)),
        }
    }
}

/// The commented sweep file `raceway init` writes for the sweep `name`, to
/// the file `file` (as named in its comments).
pub fn template(name: &str, file: &str) -> String {
    let defaults = keys::defaults();
    let mut out = format!(
        "# {name}: a raceway sweep file, written by `raceway init`.\n\
         #\n\
         # Every key is here at its default, commented out, with its unit, its range\n\
         # and what it is: uncomment a line to fix the key, or move it to [grid] as a\n\
         # list (or a range) to sweep it. `speed_rpm` has no default; it is set to\n\
         # 600 rpm so that the file runs as it is: `raceway plan {file}`, then\n\
         # `raceway run {file}`. sweeps/README.md explains every key.\n\
         #\n\
         # For checks and completion in an editor (taplo, Even Better TOML): write\n\
         # `raceway schema > raceway.schema.json` and make the first line of this\n\
         # file `#:schema ./raceway.schema.json`.\n\
         name = \"{name}\"\n\
         description = \"\"\n\n\
         [model]\n"
    );
    key_lines(&mut out, Section::Model, &defaults);
    out.push_str("\n[solver]\n");
    key_lines(&mut out, Section::Solver, &defaults);
    out.push_str(
        "\n# Axes: the cases are their cartesian product, the last varying fastest. A\n\
         # key is fixed above or an axis here, not both (move speed_rpm here to sweep it).\n\
         # [grid]\n\
         # speed_rpm = [300, 600, 900, 1200]               # a list, each value once\n\
         # load_n = { start = 500, stop = 2000, num = 4 }  # num values, ends included\n\
         # record_s = { start = 0.5, stop = 2.0, step = 0.5 }\n\
         \n\
         # Design-of-experiments sampling of real-valued keys (instead of or besides\n\
         # [grid]; a sampled key is neither fixed nor an axis).\n\
         # [sample]\n",
    );
    for s in SAMPLE_SETTINGS {
        let example = match s.name {
            "method" => format!("\"{}\"", crate::sweep::sample::METHODS[0]),
            "n" => "16".into(),
            "seed" => "1".into(),
            "second_order" => "false".into(),
            "levels" => "4".into(),
            _ => "…".into(),
        };
        let choices = if s.kind == "boolean" {
            ": true or false".into()
        } else if s.kind == "string" {
            format!(": {}", crate::text::quoted(crate::sweep::sample::METHODS))
        } else {
            match s.range.1 {
                Some(max) => format!(", {}..={max}", s.range.0),
                None => format!(", >= {}", s.range.0),
            }
        };
        out.push_str(&format!(
            "# {} = {example}   # {}{choices}\n",
            s.name, s.doc
        ));
    }
    out.push_str(
        "# defect_amplitude_um = { min = 1, max = 40, scale = \"log\" }   # min < max; log: min > 0\n\
         \n\
         [output]\n",
    );
    for (name, _, default, doc) in OUTPUT {
        out.push_str(&format!("# {doc}\n"));
        match default {
            Some(d) => out.push_str(&format!("# {name} = {d}\n")),
            None => out.push_str(&format!("# {name} = 1000\n")),
        }
    }
    out
}

/// Writes `text` to `path`, which must not exist.
pub fn write_new(path: &Path, text: &str) -> Result<()> {
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path);
    let mut file = match file {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            return Err(Error::invalid_argument(
                "NAME",
                format!(
                    "{} exists: raceway init does not overwrite a file; give another NAME, or \
                     remove {} first",
                    path.display(),
                    path.display()
                ),
            ));
        }
        other => other.map_err(|e| Error::io("creating", path, e))?,
    };
    file.write_all(text.as_bytes())
        .and_then(|()| file.sync_all())
        .map_err(|e| Error::io("writing", path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::Sweep;

    #[test]
    fn the_template_parses_and_has_one_case_at_the_defaults() {
        let text = template("start", "start.toml");
        let s = Sweep::parse("start.toml", &text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(s.name, "start");
        assert_eq!(s.case_count, 1);
        let mut expected = keys::defaults();
        expected[keys::index("speed_rpm").unwrap()] = Value::Real(600.0);
        keys::blank_inapplicable(&mut expected);
        assert_eq!(s.case_values(0), expected);
    }

    #[test]
    fn every_commented_key_uncommented_still_parses() {
        // Each default, written as init writes it, is a valid value.
        let text = template("all", "all.toml");
        let mut examples = false;
        let uncommented: String = text
            .lines()
            .map(|l| {
                // Not the [grid] and [sample] examples.
                if l == "# [grid]" {
                    examples = true;
                } else if l == "[output]" {
                    examples = false;
                }
                if examples {
                    return format!("{l}\n");
                }
                let body = l.strip_prefix("# ").unwrap_or(l);
                let is_key = KEYS
                    .iter()
                    .any(|k| body.starts_with(&format!("{} = ", k.name)))
                    && !body.starts_with("rtol")
                    && !keys::HOUSING_KEYS.iter().any(|h| body.starts_with(h))
                    && !body.starts_with("sensor_damping_ratio");
                let is_output = ["spectra = ", "waveforms = ", "poincare = "]
                    .iter()
                    .any(|o| body.starts_with(o));
                if (is_key || is_output) && l.starts_with("# ") {
                    format!("{body}\n")
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
        let s =
            Sweep::parse("all.toml", &uncommented).unwrap_or_else(|e| panic!("{e}\n{uncommented}"));
        assert_eq!(s.case_count, 1);
        assert!(uncommented.contains("\nload_n = 1000\n"), "{uncommented}");
    }

    #[test]
    fn every_key_is_in_the_template_with_its_unit_and_range() {
        let text = template("t", "t.toml");
        for k in KEYS {
            assert!(text.contains(&format!("{} =", k.name)), "{}", k.name);
            let range = k.range_text();
            assert!(text.contains(&range), "{}: {range}", k.name);
        }
        assert!(text.contains("(rpm; (0, 100000];"), "{text}");
    }

    #[test]
    fn shipped_is_every_toml_file_of_sweeps() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps");
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| {
                let name = e.unwrap().file_name().to_string_lossy().into_owned();
                name.strip_suffix(".toml").map(str::to_string)
            })
            .collect();
        files.sort();
        let names: Vec<String> = SHIPPED.iter().map(|(n, _)| n.to_string()).collect();
        assert_eq!(names, files, "embed every sweeps/*.toml in SHIPPED");
        for (name, text) in SHIPPED {
            let on_disk = std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap();
            assert_eq!(*text, on_disk);
        }
        for (name, text) in SHIPPED_TABLES {
            assert_eq!(*text, std::fs::read_to_string(dir.join(name)).unwrap());
        }
        assert_eq!(
            tables_of(shipped("rig-conditions").unwrap()),
            SHIPPED_TABLES.to_vec()
        );
    }

    #[test]
    fn shipped_names_and_renaming() {
        assert!(shipped("paper-speed").is_ok());
        assert!(shipped("paper-speed.toml").is_ok());
        assert!(shipped("sweeps/faults.toml").is_ok());
        let e = shipped("paper-sped").unwrap_err().to_string();
        assert!(e.contains("did you mean `paper-speed`?"), "{e}");
        assert!(
            shipped("faults")
                .unwrap()
                .starts_with("#:schema ./raceway.schema.json\n")
        );
        assert!(copied(shipped("faults").unwrap()).starts_with("# The three classic faults"));
        let text = renamed(shipped("paper-speed").unwrap(), "mine");
        let s = Sweep::parse("mine.toml", &text).unwrap();
        assert_eq!(s.name, "mine");
        assert_eq!(s.case_count, 4);
        assert_eq!(target("a/b.toml"), (PathBuf::from("a/b.toml"), "b".into()));
        assert_eq!(target("rig"), (PathBuf::from("rig.toml"), "rig".into()));
    }
}
