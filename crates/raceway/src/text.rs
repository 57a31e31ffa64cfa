//! Small text helpers shared by every stage (a leaf: it imports nothing
//! of the crate).

/// The closest of `candidates` to `word`, if any is close enough to be a
/// likely typo.
pub fn closest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .into_iter()
        .map(|c| (strsim::jaro_winkler(word, c), c))
        .filter(|(score, c)| *score >= 0.8 || strsim::damerau_levenshtein(word, c) <= 1)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

/// The message of a caught panic (a `&str` or `String` payload), if it has one.
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> Option<String> {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
}

/// `n` and the noun for it: `count(1, "case", "cases")` is "1 case",
/// `count(2, "case", "cases")` "2 cases".
pub fn count(n: usize, one: &str, many: &str) -> String {
    if n == 1 {
        format!("1 {one}")
    } else {
        format!("{n} {many}")
    }
}

/// Words in double quotes, comma-separated: `"sine", "flat", "dent"`.
pub fn quoted(words: &[&str]) -> String {
    words
        .iter()
        .map(|w| format!("\"{w}\""))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A size in the unit that reads best: "512 MiB", "1.5 GiB".
pub fn fmt_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    let (value, unit) = if b >= (1u64 << 40) as f64 {
        (b / (1u64 << 40) as f64, "TiB")
    } else if b >= (1u64 << 30) as f64 {
        (b / (1u64 << 30) as f64, "GiB")
    } else if b >= (1u64 << 20) as f64 {
        (b / (1u64 << 20) as f64, "MiB")
    } else if b >= 1024.0 {
        (b / 1024.0, "KiB")
    } else {
        return format!("{bytes} B");
    };
    if value >= 100.0 {
        format!("{value:.0} {unit}")
    } else {
        format!("{value:.1} {unit}")
    }
}

/// A duration in words: "0.4 s", "12 s", "5.0 min", "3.2 h", "2.1 days",
/// "1.6 years".
pub fn fmt_duration(s: f64) -> String {
    if s < 0.05 {
        return "under 0.1 s".into();
    }
    let (value, unit) = if s < 60.0 {
        (s, "s")
    } else if s < 3600.0 {
        (s / 60.0, "min")
    } else if s < 48.0 * 3600.0 {
        (s / 3600.0, "h")
    } else if s < 365.25 * 86400.0 {
        (s / 86400.0, "days")
    } else {
        (s / (365.25 * 86400.0), "years")
    };
    if value < 10.0 {
        format!("{value:.1} {unit}")
    } else {
        format!("{value:.0} {unit}")
    }
}

#[cfg(test)]
mod tests {
    use super::{count, fmt_duration};

    #[test]
    fn durations_read_in_their_unit() {
        assert_eq!(fmt_duration(0.42), "0.4 s");
        assert_eq!(fmt_duration(0.001), "under 0.1 s");
        assert_eq!(fmt_duration(90.0), "1.5 min");
        assert_eq!(fmt_duration(7200.0), "2.0 h");
        assert_eq!(fmt_duration(7.0 * 86400.0), "7.0 days");
        assert_eq!(fmt_duration(200.0 * 86400.0), "200 days");
        assert_eq!(fmt_duration(1e9 * 0.052), "1.6 years");
    }

    #[test]
    fn count_says_one_case_and_two_cases() {
        assert_eq!(count(0, "case", "cases"), "0 cases");
        assert_eq!(count(1, "case", "cases"), "1 case");
        assert_eq!(count(2, "thread", "threads"), "2 threads");
    }
}
