//! Writing results: whole files or nothing (write to a temporary file beside the target, then
//! rename), and the CSV/JSON formats the CLI and the experiments share.

use crate::error::{PbmError, Result};
use std::path::Path;

fn io_err(path: &Path, e: impl std::fmt::Display) -> PbmError {
    PbmError::Io { path: path.display().to_string(), reason: e.to_string() }
}

/// Create `dir` and its parents if missing.
pub fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))
}

/// Write `bytes` to `path` atomically: a reader sees the old file, or the whole new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let file_name = path.file_name().ok_or_else(|| io_err(path, "not a file path"))?;
    let tmp = path.with_file_name(format!(".{}.{}.tmp", file_name.to_string_lossy(), std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| io_err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io_err(path, e)
    })
}

/// A number as data files write it: the shortest digits that read back to the same `f64`, in
/// plain decimals for `10⁻⁴ ≤ |x| < 10¹⁵` and in exponent form outside (`1e-300`,
/// `6.162975822039155e-31`: never hundreds of digits). Zero, `inf` and `NaN` as Rust spells them.
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || !a.is_finite() || (1e-4..1e15).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// A CSV table: a header line and rows of numbers ([`Num`]: shortest round-trip formatting, so
/// reruns with the same inputs produce identical files).
pub fn csv_string(header: &[&str], rows: impl IntoIterator<Item = Vec<f64>>) -> String {
    let mut s = header.join(",");
    s.push('\n');
    for row in rows {
        let line: Vec<String> = row.iter().map(|v| Num(*v).to_string()).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    s
}

/// Serialise `value` as pretty JSON and write it atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| io_err(path, e))?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::Num;

    #[test]
    fn data_numbers_read_back_exactly_and_never_run_to_hundreds_of_digits() {
        let cases = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e-4,
            9.999e14,
            1e15,
            1e-300,
            6.162975822039155e-31,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            0.1 + 0.2,
            -3.14159e-7,
        ];
        for x in cases {
            let s = Num(x).to_string();
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{x:?} written as {s}");
            assert!(s.len() <= 24, "{x:?} written as {s} ({} characters)", s.len());
        }
        assert_eq!(Num(1e-300).to_string(), "1e-300");
        assert_eq!(Num(6.162975822039155e-31).to_string(), "6.162975822039155e-31");
        assert_eq!(Num(0.25).to_string(), "0.25");
        assert_eq!(Num(f64::INFINITY).to_string(), "inf");
    }
}
