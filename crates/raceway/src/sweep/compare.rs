//! What determines a sweep's cases, and what changed between two sweeps.
//!
//! A results folder is resumable by a sweep file whose *cases* are the
//! same: comments, layout, key order, the description, `600` for `600.0`
//! change the file's bytes, not the cases. [`Sweep::cases_sha256`] hashes
//! the validated sweep (name, every key's value and origin, the axes, the
//! sample's points, the output settings); [`changes`] says, key by key,
//! what differs when it does.

use std::fmt::Write;

use crate::sweep::Sweep;
use crate::sweep::keys::KEYS;
use crate::sweep::parse::sha256_hex;

impl Sweep {
    /// The canonical text of what determines the cases (see the module
    /// docs): values in `{:?}` form, which round-trips every f64.
    fn canonical_cases_text(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(t, "name {:?}", self.name);
        for (i, key) in KEYS.iter().enumerate() {
            let _ = writeln!(
                t,
                "key {} {:?} {:?}",
                key.name, self.base[i], self.origin[i]
            );
        }
        for axis in &self.axes {
            let _ = writeln!(t, "axis {} {:?}", KEYS[axis.key].name, axis.values);
        }
        if let Some(s) = &self.sample {
            let _ = writeln!(
                t,
                "sample {} n {} seed {:?}",
                s.method.as_str(),
                s.n,
                s.seed
            );
            for (j, p) in s.params.iter().enumerate() {
                let points: Vec<f64> = (0..s.n).map(|i| s.value(i, j)).collect();
                let _ = writeln!(
                    t,
                    "sampled {} {:?} {:?} {:?} {points:?}",
                    KEYS[p.key].name, p.min, p.max, p.scale
                );
            }
        }
        let _ = writeln!(t, "output {:?}", self.output);
        t
    }

    /// sha256 of what determines the cases (not of the file's bytes: see
    /// the module docs), lower-case hex.
    pub fn cases_sha256(&self) -> String {
        sha256_hex(self.canonical_cases_text().as_bytes())
    }
}

/// What differs between the cases of `old` and `new`, one line each, in
/// file units: "`load_n`: 1000 (fixed) then, 500 (fixed) now".
pub fn changes(old: &Sweep, new: &Sweep) -> Vec<String> {
    let mut out = Vec::new();
    if old.name != new.name {
        out.push(format!("`name`: {:?} then, {:?} now", old.name, new.name));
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
        let origin = format!("{:?}", s.origin[i]).to_lowercase();
        format!("{} ({origin})", s.base[i])
    };
    for (i, key) in KEYS.iter().enumerate() {
        let (a, b) = (describe(old, i), describe(new, i));
        if a != b {
            out.push(format!("`{}`: {a} then, {b} now", key.name));
        }
    }
    let order = |s: &Sweep| -> Vec<&str> { s.axes.iter().map(|a| KEYS[a.key].name).collect() };
    if out.is_empty() && order(old) != order(new) {
        out.push(format!(
            "the order of the [grid] axes: {} then, {} now (it numbers the cases)",
            order(old).join(", "),
            order(new).join(", ")
        ));
    }
    let sample = |s: &Sweep| {
        s.sample
            .as_ref()
            .map(|x| format!("{} n = {} seed = {:?}", x.method.as_str(), x.n, x.seed))
    };
    if sample(old) != sample(new) {
        out.push(format!(
            "[sample]: {} then, {} now",
            sample(old).unwrap_or_else(|| "none".into()),
            sample(new).unwrap_or_else(|| "none".into())
        ));
    }
    if old.output != new.output {
        out.push(format!(
            "[output]: {:?} then, {:?} now",
            old.output, new.output
        ));
    }
    if out.is_empty() && old.cases_sha256() != new.cases_sha256() {
        out.push("the sampled points".into());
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
    fn a_changed_value_is_named() {
        let a = Sweep::parse("a.toml", BASE).unwrap();
        let b = Sweep::parse("b.toml", &BASE.replace("load_n = 1000", "load_n = 500")).unwrap();
        assert_ne!(a.cases_sha256(), b.cases_sha256());
        assert_eq!(
            changes(&a, &b),
            ["`load_n`: 1000 (fixed) then, 500 (fixed) now"]
        );
        let c = Sweep::parse("c.toml", &BASE.replace("[600, 900]", "[600, 900, 1200]")).unwrap();
        assert_eq!(
            changes(&a, &c),
            ["`speed_rpm`: the axis [600, 900] then, the axis [600, 900, 1200] now"]
        );
    }
}
