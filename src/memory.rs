//! What a run may use, checked before allocating: the memory available to this process and the
//! free disk space at an output path, and the one-line refusal when an estimate exceeds them.
//!
//! - **Memory**: `MemAvailable` of `/proc/meminfo` (the kernel's estimate of what can be
//!   allocated without swapping), capped by the control group's limit less its usage
//!   (`/sys/fs/cgroup/memory.max − memory.current`, cgroup v2; `memory/memory.limit_in_bytes −
//!   memory.usage_in_bytes`, v1). Unknown (no `/proc`) means no check.
//! - **Disk**: `statvfs(2)` of the nearest existing folder of the path: `f_bavail · f_frsize`,
//!   the blocks an unprivileged process may still write.
//!
//! Estimates are `f64` bytes, so sizes of absurd parameters (`guides=1000000000`, `--steps
//! 18446744073709551615`) are computed without overflow and refused.

use crate::error::{PbmError, Result};
use std::path::Path;

pub use crate::error::Bytes;

/// A `key:  N kB` line of `/proc/meminfo`, in bytes.
fn meminfo(text: &str, key: &str) -> Option<f64> {
    let line = text.lines().find(|l| l.starts_with(key) && l[key.len()..].starts_with(':'))?;
    let kb: f64 = line[key.len() + 1..].trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb * 1024.0)
}

/// A number of bytes in a cgroup file (`None` for `max`, missing, or a limit ≥ 2⁶² meaning none).
fn cgroup_value(path: &str) -> Option<f64> {
    let v: f64 = std::fs::read_to_string(path).ok()?.trim().parse().ok()?;
    (v < 4.6e18).then_some(v)
}

/// The memory this process can still allocate (bytes), if known: see the module docs.
pub fn available_memory() -> Option<f64> {
    let avail = meminfo(&std::fs::read_to_string("/proc/meminfo").ok()?, "MemAvailable")?;
    let group = [
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ]
    .iter()
    .find_map(|(max, cur)| Some((cgroup_value(max)? - cgroup_value(cur).unwrap_or(0.0)).max(0.0)));
    Some(group.map_or(avail, |g| g.min(avail)))
}

/// Free space (bytes) an unprivileged process may write at `path`, or at its nearest existing
/// ancestor (the current folder for a relative path with none), if known.
pub fn free_disk(path: &Path) -> Option<f64> {
    use std::os::unix::ffi::OsStrExt;
    let mut p = if path.as_os_str().is_empty() { Path::new(".") } else { path };
    while std::fs::symlink_metadata(p).is_err() {
        p = match p.parent() {
            Some(q) if !q.as_os_str().is_empty() => q,
            _ => Path::new("."),
        };
    }
    let c = std::ffi::CString::new(p.as_os_str().as_bytes()).ok()?;
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a valid NUL-terminated path and `s` a writable statvfs.
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut s) };
    (rc == 0).then(|| s.f_bavail as f64 * s.f_frsize as f64)
}

/// An error naming `what`, the estimate and the memory available when `need` bytes do not fit
/// (no error when the available memory is unknown).
pub fn ensure_memory(what: impl FnOnce() -> String, need: f64) -> Result<()> {
    match available_memory() {
        Some(avail) if !(need <= avail) => {
            Err(PbmError::TooLarge { what: what(), resource: "memory".into(), need, available: avail })
        }
        _ => Ok(()),
    }
}

/// An error naming `what`, the estimate and the free space when `need` bytes do not fit on the
/// disk holding `path`.
pub fn ensure_disk(what: impl FnOnce() -> String, need: f64, path: &Path) -> Result<()> {
    match free_disk(path) {
        Some(free) if !(need <= free) => Err(PbmError::TooLarge {
            what: what(),
            resource: format!("disk space at '{}'", path.display()),
            need,
            available: free,
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_are_written_with_binary_prefixes() {
        assert_eq!(Bytes(512.0).to_string(), "512 B");
        assert_eq!(Bytes(1536.0).to_string(), "1.5 KiB");
        assert_eq!(Bytes(22.3 * 1024f64.powi(3)).to_string(), "22.3 GiB");
        assert_eq!(Bytes(1.9 * 1024f64.powi(4)).to_string(), "1.9 TiB");
        assert_eq!(Bytes(f64::INFINITY).to_string(), "inf YiB");
        assert!(Bytes(1e300).to_string().ends_with("e275 YiB"), "{}", Bytes(1e300));
    }

    #[test]
    fn meminfo_lines_are_read_in_bytes() {
        let text = "MemTotal:       24000000 kB\nMemAvailable:   22097852 kB\n";
        assert_eq!(meminfo(text, "MemAvailable"), Some(22097852.0 * 1024.0));
        assert_eq!(meminfo(text, "Mem"), None);
    }

    #[test]
    fn this_machine_reports_memory_and_disk_and_refuses_the_impossible() {
        let m = available_memory().expect("/proc/meminfo");
        assert!(m > 1e6 && m < 1e15, "{m}");
        let d = free_disk(&std::env::temp_dir().join("no/such/folder")).expect("statvfs");
        assert!(d > 0.0, "{d}");
        let e = ensure_memory(|| "a test".into(), 1e30).unwrap_err().to_string();
        assert!(
            e.starts_with("a test needs an estimated ")
                && e.contains(" of memory but ")
                && e.ends_with(" is available"),
            "{e}"
        );
        assert!(ensure_memory(|| "a test".into(), 1.0).is_ok());
        assert!(ensure_disk(|| "x".into(), f64::INFINITY, Path::new("/tmp")).is_err());
    }
}
