//! `raceway schema`: a JSON Schema (draft 2020-12) of the sweep file,
//! generated from the key table ([`keys::KEYS`]: names, units, kinds,
//! ranges) and the defaults the parser starts from ([`keys::defaults`]), so
//! that editors (taplo, Even Better TOML) and validators (check-jsonschema)
//! check a file as the parser reads it. Shipped as
//! `sweeps/raceway.schema.json`; a test keeps the two equal.
//!
//! The schema accepts every form the parser accepts: a fixed key is one
//! value in its own table (`[model]` or `[solver]`), a grid axis is a list
//! (each value once) or a `{ start, stop, num }` / `{ start, stop, step }`
//! range (not for word keys), a sampled key is `{ min, max, scale }`; every
//! table has `additionalProperties: false`, as the wire structs have
//! `deny_unknown_fields`. It checks less than the parser: what ties keys
//! together (a key both fixed and an axis, the RK4 step dividing the sample
//! period, the balls fitting on the pitch circle...) is the parser's alone.
//!
//! `[sample]`'s settings are one list, [`SAMPLE_SETTINGS`]: a new sampling
//! method or setting is a row there (and a word in `sample::METHODS`).

use serde_json::{Map, Value as Json, json};

use crate::sweep::MAX_AXIS_LEN;
use crate::sweep::keys::{self, Bound, KEYS, Key, Kind, Section, Value};
use crate::sweep::sample;

/// The draft the schemas follow.
pub const DRAFT: &str = "https://json-schema.org/draft/2020-12/schema";

/// Which methods of `[sample]` need a setting.
#[derive(Clone, Copy, Debug)]
pub enum Needed {
    /// Every method.
    Always,
    /// These methods (others accept it and ignore it).
    By(&'static [&'static str]),
    /// Optional, and allowed only with these methods.
    OnlyWith(&'static [&'static str]),
}

/// One setting of `[sample]` (not a sampled parameter).
#[derive(Clone, Copy, Debug)]
pub struct SampleSetting {
    /// The key in `[sample]`.
    pub name: &'static str,
    /// Its JSON type: "string" (then one of [`sample::METHODS`]),
    /// "integer" or "boolean".
    pub kind: &'static str,
    /// Smallest and largest whole number (integers only).
    pub range: (u64, Option<u64>),
    /// The integer must be a multiple of this (1: any).
    pub multiple_of: u64,
    /// Which methods need it.
    pub needed: Needed,
    /// What it is.
    pub doc: &'static str,
}

/// `[sample]`'s settings, in the order `raceway init` writes them. **Add a
/// row here** when `[sample]` gains a setting (and its method's word to
/// `sample::METHODS`); the test `sample_settings_are_the_parsers` fails
/// until the two agree.
pub const SAMPLE_SETTINGS: &[SampleSetting] = &[
    SampleSetting {
        name: "method",
        kind: "string",
        range: (0, None),
        multiple_of: 1,
        needed: Needed::Always,
        doc: "the sampling method (not the solver's `method`)",
    },
    SampleSetting {
        name: "n",
        kind: "integer",
        range: (1, Some(sample::MAX_POINTS as u64)),
        multiple_of: 1,
        needed: Needed::Always,
        doc: "number of points (saltelli: base points N, a power of two, at least 4; morris: trajectories r)",
    },
    SampleSetting {
        name: "seed",
        kind: "integer",
        range: (0, None),
        multiple_of: 1,
        needed: Needed::By(&["latin-hypercube", "random", "morris"]),
        doc: "seed of the generator (not used by sobol and saltelli)",
    },
    SampleSetting {
        name: "second_order",
        kind: "boolean",
        range: (0, None),
        multiple_of: 1,
        needed: Needed::OnlyWith(&["saltelli"]),
        doc: "saltelli: also the BA_i blocks, for second-order indices (N × (2k + 2) cases, else N × (k + 2)); default false",
    },
    SampleSetting {
        name: "levels",
        kind: "integer",
        range: (2, Some(1000)),
        multiple_of: 2,
        needed: Needed::OnlyWith(&["morris"]),
        doc: "morris: the grid's levels p, even; default 4",
    },
];

/// The unit as a reader says it.
fn unit_words(key: &Key) -> String {
    match (key.kind, key.unit) {
        (Kind::Choice(words), _) => format!("one of {}", crate::text::quoted(words)),
        (_, "1") => "dimensionless".into(),
        (_, u) => u.to_string(),
    }
}

/// "shaft speed N (rpm; > 0; default 600)": what `raceway schema` and
/// `raceway init` say of a key.
pub fn describe(key: &Key, default: &Value) -> String {
    let mut parts = vec![unit_words(key)];
    let range = key.range_text();
    if !range.is_empty() {
        parts.push(range);
    }
    parts.push(match (key.name, default) {
        (_, Value::Absent) if key.name == "speed_rpm" => {
            "no default: set it in [model], [grid] or [sample]".into()
        }
        (_, Value::Absent) => "no default".into(),
        (_, v) => format!("default {v}"),
    });
    let mut text = format!("{} ({})", key.doc, parts.join("; "));
    if key.name == "rtol" {
        text.push_str(", adaptive only");
    } else if key.name == "step_s" {
        text.push_str(", rk4 only");
    }
    text
}

/// `minimum`/`exclusiveMinimum` and the maximum of `key` on `obj`; with
/// `closed`, an exclusive end as an inclusive one (for bounds of a sampled
/// range, whose points need not reach its ends).
fn put_bounds(obj: &mut Map<String, Json>, key: &Key, closed: bool) {
    let mut put = |b: Option<Bound>, inclusive: &str, exclusive: &str| match b {
        Some(Bound::Inclusive(x)) => {
            obj.insert(inclusive.into(), number(key, x));
        }
        Some(Bound::Exclusive(x)) if closed => {
            obj.insert(inclusive.into(), number(key, x));
        }
        Some(Bound::Exclusive(x)) => {
            obj.insert(exclusive.into(), number(key, x));
        }
        None => {}
    };
    put(key.min, "minimum", "exclusiveMinimum");
    put(key.max, "maximum", "exclusiveMaximum");
}

/// `x` as JSON: a whole number for count keys.
fn number(key: &Key, x: f64) -> Json {
    match key.kind {
        Kind::Count if x.fract() == 0.0 && x.abs() < 1e15 => json!(x as i64),
        _ => json!(x),
    }
}

/// The JSON type of one value of `key`, with its range.
fn value_type(key: &Key, closed: bool) -> Map<String, Json> {
    let mut obj = Map::new();
    match key.kind {
        Kind::Real => {
            obj.insert("type".into(), json!("number"));
        }
        Kind::Count => {
            obj.insert("type".into(), json!("integer"));
        }
        Kind::Choice(words) => {
            obj.insert("type".into(), json!("string"));
            obj.insert("enum".into(), json!(words));
        }
    }
    put_bounds(&mut obj, key, closed);
    obj
}

/// `$defs/<key>`: one value of the key, described, with its default.
fn value_def(key: &Key, default: &Value) -> Json {
    let mut obj = Map::new();
    obj.insert("description".into(), json!(describe(key, default)));
    obj.extend(value_type(key, false));
    if *default != Value::Absent {
        obj.insert("default".into(), default.to_json());
    }
    Json::Object(obj)
}

fn value_ref(key: &Key) -> Json {
    json!({ "$ref": format!("#/$defs/{}", key.name) })
}

/// A grid axis of `key`: a list of values, each once, or (not for words)
/// a range.
fn axis(key: &Key) -> Json {
    let list = json!({
        "type": "array",
        "minItems": 1,
        "maxItems": MAX_AXIS_LEN,
        "uniqueItems": true,
        "items": value_ref(key),
    });
    let description = format!(
        "axis of `{}`: {} ({}); the cases are the axes' cartesian product",
        key.name,
        match key.kind {
            Kind::Choice(_) => "a list of words",
            _ => "a list of values, { start, stop, num } or { start, stop, step }",
        },
        unit_words(key),
    );
    if let Kind::Choice(_) = key.kind {
        let mut obj = list;
        obj["description"] = json!(description);
        return obj;
    }
    // Both ends of a `num` range are values; of a `step` range only the
    // start (the last value may fall short of `stop`).
    let end = Json::Object(value_type(key, false));
    let num_range = json!({
        "type": "object",
        "properties": {
            "start": end,
            "stop": end,
            "num": { "type": "integer", "minimum": 1, "maximum": MAX_AXIS_LEN,
                     "description": "number of values, both ends included" },
        },
        "required": ["start", "stop", "num"],
        "additionalProperties": false,
    });
    let step_range = json!({
        "type": "object",
        "properties": {
            "start": end,
            "stop": { "type": "number" },
            "step": { "type": "number", "not": { "const": 0 },
                      "description": "start, start + step, ... up to stop (inclusive, to rounding)" },
        },
        "required": ["start", "stop", "step"],
        "additionalProperties": false,
    });
    json!({
        "description": description,
        "anyOf": [list, num_range, step_range],
    })
}

/// A free range of a real key: `{ min, max, scale }` (`[sample]`'s sampled
/// parameters and `[fit]`'s free parameters).
pub(crate) fn bounded_range(key: &Key, what: &str) -> Json {
    let end = Json::Object(value_type(key, true));
    json!({
        "description": format!("{what} `{}` ({}): min < max, scale \"linear\" or \"log\" (log: min > 0)", key.name, unit_words(key)),
        "type": "object",
        "properties": {
            "min": end,
            "max": end,
            "scale": { "type": "string", "enum": ["linear", "log"], "default": "linear" },
        },
        "required": ["min", "max"],
        "additionalProperties": false,
        "if": { "properties": { "scale": { "const": "log" } }, "required": ["scale"] },
        "then": { "properties": { "min": { "exclusiveMinimum": 0 } } },
    })
}

/// A table of fixed values: the keys of `section`, one value each.
pub(crate) fn fixed_table(section: Section) -> Json {
    let properties: Map<String, Json> = KEYS
        .iter()
        .filter(|k| k.section == section)
        .map(|k| (k.name.to_string(), value_ref(k)))
        .collect();
    json!({
        "description": match section {
            Section::Model => "[model]: fixed physical parameters, one value each (MODEL.md §1)",
            Section::Solver => "[solver]: fixed integration and recording settings (MODEL.md §6)",
        },
        "type": "object",
        "properties": properties,
        "additionalProperties": false,
    })
}

/// `$defs`: one value of every key.
pub(crate) fn value_defs() -> Map<String, Json> {
    let defaults = keys::defaults();
    KEYS.iter()
        .zip(&defaults)
        .map(|(k, d)| (k.name.to_string(), value_def(k, d)))
        .collect()
}

/// The `name` key: a folder name.
pub(crate) fn name_property(what: &str) -> Json {
    json!({
        "description": format!("{what}; a folder name: letters, digits, '-', '_' and '.', not starting with '.'"),
        "type": "string",
        "pattern": "^[A-Za-z0-9_-][A-Za-z0-9_.-]*$",
        "maxLength": crate::sweep::parse::MAX_NAME_LEN,
    })
}

fn sample_table() -> Json {
    let mut properties = Map::new();
    let mut required = Vec::new();
    let mut conditions = Vec::new();
    for s in SAMPLE_SETTINGS {
        let mut obj = Map::new();
        obj.insert("description".into(), json!(s.doc));
        obj.insert("type".into(), json!(s.kind));
        match s.kind {
            "string" => {
                obj.insert("enum".into(), json!(sample::METHODS));
            }
            "integer" => {
                obj.insert("minimum".into(), json!(s.range.0));
                if let Some(max) = s.range.1 {
                    obj.insert("maximum".into(), json!(max));
                }
                if s.multiple_of > 1 {
                    obj.insert("multipleOf".into(), json!(s.multiple_of));
                }
            }
            _ => {}
        }
        properties.insert(s.name.into(), Json::Object(obj));
        match s.needed {
            Needed::Always => required.push(s.name),
            Needed::By(methods) => conditions.push(json!({
                "if": { "properties": { "method": { "enum": methods } }, "required": ["method"] },
                "then": { "required": [s.name] },
            })),
            Needed::OnlyWith(methods) => conditions.push(json!({
                "if": { "required": [s.name] },
                "then": { "properties": { "method": { "enum": methods } } },
            })),
        }
    }
    for k in KEYS.iter().filter(|k| k.kind == Kind::Real) {
        properties.insert(k.name.into(), bounded_range(k, "sampled"));
    }
    let mut obj = json!({
        "description": "[sample]: design-of-experiments sampling of real-valued keys (sweeps/README.md)",
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    });
    if !conditions.is_empty() {
        obj["allOf"] = json!(conditions);
    }
    obj
}

/// `[output]`'s keys: name, JSON type, default (None: none), what it does.
pub const OUTPUT: &[(&str, &str, Option<bool>, &str)] = &[
    (
        "spectra",
        "boolean",
        Some(false),
        "write spectra.parquet (case_id, freq_hz, amp_ms2, env_amp_ms2sq)",
    ),
    (
        "spectra_max_hz",
        "number",
        None,
        "highest frequency written to spectra.parquet, Hz, > 0 (default: all bins up to f_sr/2); needs spectra = true",
    ),
    (
        "waveforms",
        "boolean",
        Some(false),
        "write waveforms.parquet (case_id, t_s, accel_y_ms2)",
    ),
    (
        "poincare",
        "boolean",
        Some(false),
        "write poincare.parquet (case_id, k, y_um): the stroboscopic section",
    ),
];

fn output_table() -> Json {
    let properties: Map<String, Json> = OUTPUT
        .iter()
        .map(|(name, kind, default, doc)| {
            let mut obj = json!({ "description": doc, "type": kind });
            if let Some(d) = default {
                obj["default"] = json!(d);
            }
            if *name == "spectra_max_hz" {
                obj["exclusiveMinimum"] = json!(0);
            }
            (name.to_string(), obj)
        })
        .collect();
    json!({
        "description": "[output]: which tables besides cases.parquet are written",
        "type": "object",
        "properties": properties,
        "additionalProperties": false,
        "dependentSchemas": {
            "spectra_max_hz": { "properties": { "spectra": { "const": true } }, "required": ["spectra"] }
        },
    })
}

/// `[cases]`: a table file or inline rows (each a table of sweep keys).
fn cases_table() -> Json {
    let row: Map<String, Json> = KEYS.iter().map(|k| (k.name.into(), value_ref(k))).collect();
    json!({
        "description": "[cases]: explicit conditions, one case per row (times the [grid], the rows \
                        varying fastest): `file`, a CSV (with a header row) or Parquet table whose \
                        columns are sweep keys, found in the sweep file's folder; or [[cases.row]] \
                        tables, every row setting the same keys; not both",
        "type": "object",
        "properties": {
            "file": {
                "description": "the table: a .csv or .parquet file, relative to the sweep file's folder",
                "type": "string",
                "pattern": "\\.([cC][sS][vV]|[pP][aA][rR][qQ][uU][eE][tT]|[pP][qQ])$",
            },
            "row": {
                "description": "[[cases.row]]: one case each, its keys' values in their units",
                "type": "array",
                "minItems": 1,
                "maxItems": crate::sweep::cases::MAX_ROWS,
                "items": {
                    "type": "object",
                    "properties": row,
                    "minProperties": 1,
                    "additionalProperties": false,
                },
            },
        },
        "additionalProperties": false,
        "oneOf": [{ "required": ["file"] }, { "required": ["row"] }],
    })
}

/// The JSON Schema of a sweep file.
pub fn sweep_schema() -> Json {
    let grid: Map<String, Json> = KEYS.iter().map(|k| (k.name.into(), axis(k))).collect();
    let speed_somewhere: Vec<Json> = ["model", "grid", "sample"]
        .iter()
        .map(|table| {
            json!({
                "required": [table],
                "properties": { *table: { "required": ["speed_rpm"] } },
            })
        })
        .chain(std::iter::once(json!({ "required": ["cases"] })))
        .collect();
    json!({
        "$schema": DRAFT,
        "$id": "https://raceway.invalid/raceway.schema.json",
        "title": "raceway sweep file",
        "description": format!(
            "A raceway sweep file (sweeps/README.md), generated by `raceway schema` (raceway {}). \
             The parser checks more than this schema: every case's physics and the rules that tie keys together.",
            env!("CARGO_PKG_VERSION")
        ),
        "type": "object",
        "properties": {
            "name": name_property("the sweep's name, also its results folder results/<name>"),
            "description": { "description": "free text", "type": "string" },
            "model": fixed_table(Section::Model),
            "grid": {
                "description": "[grid]: axes; the cases are their cartesian product, the last axis varying fastest",
                "type": "object",
                "properties": grid,
                "additionalProperties": false,
            },
            "sample": sample_table(),
            "cases": cases_table(),
            "solver": fixed_table(Section::Solver),
            "output": output_table(),
        },
        "required": ["name"],
        "additionalProperties": false,
        "anyOf": speed_somewhere,
        "not": { "required": ["sample", "cases"] },
        "$comment": "anyOf: `speed_rpm` has no default; it is fixed in [model], an axis in [grid], sampled in [sample] or a column of [cases] (which the schema cannot see in a table file). not: [sample] and [cases] are two ways of giving the cases, one per sweep",
        "$defs": value_defs(),
    })
}

/// A schema as `raceway schema` prints it (and the shipped file holds it).
pub fn to_text(schema: &Json) -> String {
    let mut text = serde_json::to_string_pretty(schema).unwrap_or_default();
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_schema_is_the_generated_one() {
        let shipped = include_str!("../../../../sweeps/raceway.schema.json");
        assert!(
            shipped == to_text(&sweep_schema()),
            "sweeps/raceway.schema.json is not `raceway schema`'s output: regenerate it with \
             `cargo run --release -p raceway -- schema sweep > sweeps/raceway.schema.json`"
        );
    }

    #[test]
    fn sample_settings_are_the_parsers() {
        let names: Vec<&str> = SAMPLE_SETTINGS.iter().map(|s| s.name).collect();
        assert_eq!(
            names,
            sample::SAMPLE_SETTINGS,
            "[sample]'s settings changed: update schema::SAMPLE_SETTINGS"
        );
        for s in SAMPLE_SETTINGS {
            if let Needed::By(methods) | Needed::OnlyWith(methods) = s.needed {
                for m in methods {
                    assert!(sample::METHODS.contains(m), "{}: no method {m}", s.name);
                }
            }
        }
    }

    #[test]
    fn every_output_key_is_the_parsers() {
        for (name, kind, _, _) in OUTPUT {
            let value = if *kind == "boolean" { "true" } else { "100" };
            let text = format!(
                "name = \"o\"\n[model]\nspeed_rpm = 600\n[output]\nspectra = true\n{}",
                if *name == "spectra" {
                    String::new()
                } else {
                    format!("{name} = {value}\n")
                }
            );
            crate::sweep::Sweep::parse_structure("o.toml", &text)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }

    /// What the schema's ranges reject, the solver's validation rejects:
    /// the end itself when it is exclusive, and the nearest value beyond
    /// it (in a context where the key applies and the default is valid).
    #[test]
    fn the_core_rejects_every_value_beyond_a_keys_range() {
        let defaults = keys::defaults();
        let mut checked = 0;
        for (key, default) in KEYS.iter().zip(&defaults) {
            let context = match key.name {
                n if keys::HOUSING_KEYS.contains(&n) => "housing = \"pedestal\"\n",
                "sensor_damping_ratio" => "sensor_resonance_hz = 5000\n",
                _ => "",
            };
            let solver = if key.name == "rtol" {
                "method = \"adaptive\"\n"
            } else {
                ""
            };
            let sweep = |value: &str| {
                let (model, solver) = match key.section {
                    Section::Model if key.name == "speed_rpm" => {
                        (format!("speed_rpm = {value}\n"), solver.to_string())
                    }
                    Section::Model => (
                        format!("speed_rpm = 600\n{context}{} = {value}\n", key.name),
                        solver.to_string(),
                    ),
                    Section::Solver => (
                        "speed_rpm = 600\n".to_string(),
                        format!("{solver}{} = {value}\n", key.name),
                    ),
                };
                let text = format!("name = \"r\"\n[model]\n{model}[solver]\n{solver}");
                crate::sweep::Sweep::parse("r.toml", &text)
            };
            let inside = match default {
                Value::Absent => "600".to_string(),
                v => v.to_string(),
            };
            sweep(&inside).unwrap_or_else(|e| panic!("{}: the context fails: {e}", key.name));
            let beyond = |b: Bound, up: bool| {
                let x = match b {
                    Bound::Inclusive(x) | Bound::Exclusive(x) => x,
                };
                let next = match (key.kind, up) {
                    (Kind::Count, true) => x + 1.0,
                    (Kind::Count, false) => x - 1.0,
                    // Zero: the nearest value beyond that survives the
                    // conversion to SI (-5e-324 µm is -0 m).
                    (_, true) if x == 0.0 => 1e-300,
                    (_, false) if x == 0.0 => -1e-300,
                    (_, true) => x.next_up(),
                    (_, false) => x.next_down(),
                };
                let mut out = vec![next];
                if let Bound::Exclusive(x) = b {
                    out.push(x);
                }
                out
            };
            let mut values = Vec::new();
            if let Some(b) = key.min {
                values.extend(beyond(b, false));
            }
            if let Some(b) = key.max {
                values.extend(beyond(b, true));
            }
            for x in values {
                let text = match key.kind {
                    Kind::Count => format!("{}", x as i64),
                    _ => format!("{x:?}"),
                };
                assert!(
                    sweep(&text).is_err(),
                    "{} = {text} is outside the range {} but the sweep parses",
                    key.name,
                    key.range_text()
                );
                checked += 1;
            }
        }
        assert!(checked > 40, "{checked}");
    }

    #[test]
    fn every_number_key_has_a_finite_range() {
        // Issue 23: 1e308 passed validation and failed with no word of
        // its key. Every number key has both ends, but the two whose upper
        // end is a rule tying them to other keys.
        for k in KEYS {
            let numeric = !matches!(k.kind, Kind::Choice(_));
            let ruled = matches!(k.name, "step_s" | "record_s");
            assert!(
                !(numeric && !ruled && (k.min.is_none() || k.max.is_none())),
                "{}: range {}",
                k.name,
                k.range_text()
            );
        }
    }
}
