//! What determines a sweep's cases, and what changed between two sweeps.
//!
//! A results folder is resumable by a sweep file whose *cases* are the
//! same: comments, layout, key order, the description, `600` for `600.0`
//! change the file's bytes, not the cases. [`Sweep::cases_sha256`] hashes
//! the validated sweep (name, every key's value and origin, the axes, the
//! sample's points, the `[cases]` table's columns and rows, not where they
//! were read from, the output settings); [`changes`] says, key by key (and
//! row by row), what differs when it does.

use std::fmt::Write;

use crate::sweep::Sweep;
use crate::sweep::keys::KEYS;
use sha2::{Digest, Sha256};

/// A `fmt::Write` that feeds a sha256 (the canonical text is never held:
/// a 10⁷-point sample would make it hundreds of MB).
struct Hasher(Sha256);

impl Write for Hasher {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.0.update(s.as_bytes());
        Ok(())
    }
}

impl Sweep {
    /// Writes the canonical text of what determines the cases (see the
    /// module docs): values in `{:?}` form, which round-trips every f64. A
    /// key's origin is not in it (a default written out is the same case),
    /// only whether an axis or the sample sets it, which the axes and the
    /// sample say.
    fn write_canonical(&self, t: &mut dyn Write) -> std::fmt::Result {
        writeln!(t, "name {:?}", self.name)?;
        for (i, key) in KEYS.iter().enumerate() {
            writeln!(t, "key {} {:?}", key.name, self.base[i])?;
        }
        for axis in &self.axes {
            writeln!(t, "axis {} {:?}", KEYS[axis.key].name, axis.values)?;
        }
        if let Some(s) = &self.sample {
            writeln!(
                t,
                "sample {} n {} seed {:?}",
                s.method.as_str(),
                s.n,
                s.seed
            )?;
            for (j, p) in s.params.iter().enumerate() {
                write!(
                    t,
                    "sampled {} {:?} {:?} {:?}",
                    KEYS[p.key].name, p.min, p.max, p.scale
                )?;
                for i in 0..s.n {
                    write!(t, " {:?}", s.value(i, j))?;
                }
                writeln!(t)?;
            }
        }
        if let Some(table) = &self.table {
            table.write_canonical(t)?;
        }
        writeln!(t, "output {:?}", self.output)
    }

    /// sha256 of what determines the cases (not of the file's bytes: see
    /// the module docs), lower-case hex; computed once per sweep.
    pub fn cases_sha256(&self) -> String {
        self.cases_hash
            .get_or_init(|| {
                let mut h = Hasher(Sha256::new());
                let _ = self.write_canonical(&mut h);
                crate::sweep::parse::hex(&h.0.finalize())
            })
            .clone()
    }
}

/// What differs between the cases of `old` and `new`, one line each, in
/// file units: "`load_n`: 1000 then, 500 now".
pub fn changes(old: &Sweep, new: &Sweep) -> Vec<String> {
    changes_in(old, new, &|what, a, b| format!("{what}: {a} then, {b} now"))
}

/// [`changes`] in other words: `say(what, old's, new's)` makes each line
/// (merge: "`load_n`: shard-0 says 1000, shard-1 says 500").
pub fn changes_in(
    old: &Sweep,
    new: &Sweep,
    say: &dyn Fn(&str, &str, &str) -> String,
) -> Vec<String> {
    let mut out = Vec::new();
    if old.name != new.name {
        out.push(say(
            "`name`",
            &format!("{:?}", old.name),
            &format!("{:?}", new.name),
        ));
    }
    let describe = |s: &Sweep, i: usize| -> String {
        if let Some(axis) = s.axes.iter().find(|a| a.key == i) {
            let values: Vec<String> = axis.values.iter().map(ToString::to_string).collect();
            return format!("the axis [{}]", values.join(", "));
        }
        if let Some(p) = s
            .sample
            .as_ref()
            .and_then(|x| x.params.iter().find(|p| p.key == i))
        {
            return format!("sampled in {}..{} ({:?})", p.min, p.max, p.scale).to_lowercase();
        }
        if s.table.as_ref().is_some_and(|t| t.column_of(i).is_some()) {
            return "a column of [cases]".to_string();
        }
        s.base[i].to_string()
    };
    for (i, key) in KEYS.iter().enumerate() {
        let (a, b) = (describe(old, i), describe(new, i));
        if a != b {
            out.push(say(&format!("`{}`", key.name), &a, &b));
        }
    }
    let order = |s: &Sweep| -> Vec<&str> { s.axes.iter().map(|a| KEYS[a.key].name).collect() };
    if out.is_empty() && order(old) != order(new) {
        out.push(say(
            "the order of the [grid] axes (it numbers the cases)",
            &order(old).join(", "),
            &order(new).join(", "),
        ));
    }
    let mut setting = |what: &str, a: String, b: String| {
        if a != b {
            out.push(say(what, &a, &b));
        }
    };
    let none = || "none".to_string();
    let (sa, sb) = (old.sample.as_ref(), new.sample.as_ref());
    setting(
        "[sample] `method`",
        sa.map_or_else(none, |s| s.method.as_str().to_string()),
        sb.map_or_else(none, |s| s.method.as_str().to_string()),
    );
    setting(
        "[sample] `n`",
        sa.map_or_else(none, |s| s.n.to_string()),
        sb.map_or_else(none, |s| s.n.to_string()),
    );
    let seed = |s: Option<&crate::sweep::sample::Sample>| {
        s.and_then(|s| s.seed).map_or_else(none, |x| x.to_string())
    };
    setting("[sample] `seed`", seed(sa), seed(sb));
    let max_hz = |o: &crate::sweep::OutputSettings| {
        o.spectra_max_hz
            .map_or_else(|| "all bins".into(), crate::sweep::keys::fmt_real)
    };
    let (oa, ob) = (&old.output, &new.output);
    setting(
        "[output] `spectra`",
        oa.spectra.to_string(),
        ob.spectra.to_string(),
    );
    setting("[output] `spectra_max_hz`", max_hz(oa), max_hz(ob));
    setting(
        "[output] `waveforms`",
        oa.waveforms.to_string(),
        ob.waveforms.to_string(),
    );
    setting(
        "[output] `poincare`",
        oa.poincare.to_string(),
        ob.poincare.to_string(),
    );
    out.extend(table_changes(old, new, say));
    if out.is_empty() && old.cases_sha256() != new.cases_sha256() {
        out.push("the sampled points".into());
    }
    out
}

/// What differs between the `[cases]` tables of `old` and `new` (same
/// columns): the number of rows, else the first rows that differ (at most
/// three), column by column.
fn table_changes(
    old: &Sweep,
    new: &Sweep,
    say: &dyn Fn(&str, &str, &str) -> String,
) -> Vec<String> {
    let (Some(a), Some(b)) = (old.cases(), new.cases()) else {
        return Vec::new();
    };
    if a.columns() != b.columns() {
        return Vec::new();
    }
    if a.rows() != b.rows() {
        return vec![say(
            "the [cases] table's rows",
            &a.rows().to_string(),
            &b.rows().to_string(),
        )];
    }
    let mut out = Vec::new();
    for r in 0..a.rows() {
        for (c, &k) in a.columns().iter().enumerate() {
            let (x, y) = (a.value(r, c), b.value(r, c));
            if x != y {
                out.push(say(
                    &format!("[cases] row {}, `{}`", r + 1, KEYS[k].name),
                    &x.to_string(),
                    &y.to_string(),
                ));
            }
        }
        if out.len() >= 3 {
            out.push("(and maybe more rows)".to_string());
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "name = \"c\"\n# a comment\n[model]\nload_n = 1000\n[grid]\n\
                        speed_rpm = [600, 900]\n";

    #[test]
    fn comments_layout_and_number_forms_do_not_change_the_cases() {
        let a = Sweep::parse("a.toml", BASE).unwrap();
        let b = Sweep::parse(
            "b.toml",
            "# another comment\nname   = \"c\"\ndescription = \"now described\"\n\n[grid]\n\
             speed_rpm = [600.0, 9e2]   # trailing\n[model]\nload_n = 1e3\n",
        )
        .unwrap();
        assert_ne!(a.sha256, b.sha256, "the bytes differ");
        assert_eq!(a.cases_sha256(), b.cases_sha256());
        assert!(changes(&a, &b).is_empty(), "{:?}", changes(&a, &b));
    }

    #[test]
    fn a_default_written_out_is_the_same_case() {
        let a = Sweep::parse("a.toml", BASE).unwrap();
        let b = Sweep::parse(
            "b.toml",
            &BASE.replace("load_n = 1000", "load_n = 1000\ndefect_waves = 8"),
        )
        .unwrap();
        assert_eq!(a.cases_sha256(), b.cases_sha256());
        assert!(changes(&a, &b).is_empty(), "{:?}", changes(&a, &b));
    }

    #[test]
    fn output_and_sample_changes_are_named_by_key() {
        let a = Sweep::parse(
            "a.toml",
            &format!("{BASE}[output]\nspectra = true\nspectra_max_hz = 1000\n"),
        )
        .unwrap();
        let b = Sweep::parse(
            "b.toml",
            &format!("{BASE}[output]\nspectra = true\nspectra_max_hz = 999\n"),
        )
        .unwrap();
        assert_eq!(
            changes(&a, &b),
            ["[output] `spectra_max_hz`: 1000 then, 999 now"]
        );
    }

    #[test]
    fn a_changed_value_is_named() {
        let a = Sweep::parse("a.toml", BASE).unwrap();
        let b = Sweep::parse("b.toml", &BASE.replace("load_n = 1000", "load_n = 500")).unwrap();
        assert_ne!(a.cases_sha256(), b.cases_sha256());
        assert_eq!(changes(&a, &b), ["`load_n`: 1000 then, 500 now"]);
        let c = Sweep::parse("c.toml", &BASE.replace("[600, 900]", "[600, 900, 1200]")).unwrap();
        assert_eq!(
            changes(&a, &c),
            ["`speed_rpm`: the axis [600, 900] then, the axis [600, 900, 1200] now"]
        );
    }
}
