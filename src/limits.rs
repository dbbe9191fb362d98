//! Limits instead of crashes: a memory limit and a step budget.
//!
//! Sizes from the input (a generator's resolution, an OBJ file's faces, `t_end / dt`) are checked
//! with checked arithmetic and compared with these limits before anything is allocated, so that a
//! huge size is refused as bad input (exit 2, naming the file and the key) instead of aborting on
//! an allocation, wrapping around or growing memory without bound.
//!
//! - The memory limit: `--max-memory BYTES` (on `run`, `check` and `experiment`), by default the
//!   machine's memory, `min(MemTotal of /proc/meminfo, RLIMIT_AS)`, or 8 GiB when neither is known.
//! - The step budget: `--max-steps N` (on `run` and `experiment`), by default
//!   [`DEFAULT_MAX_STEPS`].
//!
//! The command line sets both once, before anything else runs ([`set_max_memory`],
//! [`set_max_steps`]); library users may do the same, or pass limits explicitly where a function
//! takes them.

use std::sync::atomic::{AtomicU64, Ordering};

/// The default step budget of one run: 1e9 steps.
pub const DEFAULT_MAX_STEPS: u64 = 1_000_000_000;

/// The memory limit when the machine's memory cannot be read: 8 GiB.
pub const FALLBACK_MEMORY: u64 = 8 << 30;

/// 0: not set (the default applies).
static MAX_MEMORY: AtomicU64 = AtomicU64::new(0);
static MAX_STEPS: AtomicU64 = AtomicU64::new(0);

/// Sets the memory limit in bytes (`None`: back to the machine's memory).
pub fn set_max_memory(bytes: Option<u64>) {
    MAX_MEMORY.store(bytes.unwrap_or(0), Ordering::Relaxed);
}

/// Sets the step budget (`None`: back to [`DEFAULT_MAX_STEPS`]).
pub fn set_max_steps(steps: Option<u64>) {
    MAX_STEPS.store(steps.unwrap_or(0), Ordering::Relaxed);
}

/// The memory limit in bytes: the one set, or [`machine_memory`].
pub fn max_memory() -> u64 {
    match MAX_MEMORY.load(Ordering::Relaxed) {
        0 => machine_memory(),
        b => b,
    }
}

/// True when the memory limit was set explicitly (the messages then name `--max-memory`).
pub fn memory_is_set() -> bool {
    MAX_MEMORY.load(Ordering::Relaxed) != 0
}

/// The step budget of one run: the one set, or [`DEFAULT_MAX_STEPS`].
pub fn max_steps() -> u64 {
    match MAX_STEPS.load(Ordering::Relaxed) {
        0 => DEFAULT_MAX_STEPS,
        n => n,
    }
}

/// The machine's memory: `min(MemTotal, RLIMIT_AS)` (either when only one is known), or
/// [`FALLBACK_MEMORY`].
pub fn machine_memory() -> u64 {
    let total = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| mem_total(&t));
    match (total, address_space_limit()) {
        (Some(a), Some(b)) => a.min(b),
        (Some(a), None) | (None, Some(a)) => a,
        (None, None) => FALLBACK_MEMORY,
    }
}

/// `MemTotal` of a /proc/meminfo text, in bytes.
pub fn mem_total(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let mut words = line["MemTotal:".len()..].split_whitespace();
    let n: u64 = words.next()?.parse().ok()?;
    let scale = match words.next() {
        Some("kB") | Some("KB") => 1024,
        None => 1,
        Some(_) => return None,
    };
    n.checked_mul(scale)
}

/// The soft limit of the address space (`ulimit -v`), when there is one.
#[cfg(unix)]
fn address_space_limit() -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the struct we own
    let ok = unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) } == 0;
    (ok && r.rlim_cur != libc::RLIM_INFINITY).then_some(r.rlim_cur)
}

#[cfg(not(unix))]
fn address_space_limit() -> Option<u64> {
    None
}

/// Reads a byte count: a whole number, optionally with a unit `k`, `M`, `G`, `T` (powers of
/// 1024; `KB`, `MiB`, `GB` ... read alike): `4000000000`, `512M`, `16G`, `1.5G`.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E' || c == '+'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let scale: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0f64.powi(2),
        "g" | "gb" | "gib" => 1024.0f64.powi(3),
        "t" | "tb" | "tib" => 1024.0f64.powi(4),
        _ => {
            return Err(format!(
                "'{text}' is not a byte count (such as 4000000000, 512M or 16G)"
            ))
        }
    };
    let v: f64 = num
        .parse()
        .map_err(|_| format!("'{text}' is not a byte count (such as 4000000000, 512M or 16G)"))?;
    let b = v * scale;
    if !(1.0..1.8e19).contains(&b) {
        return Err(format!("'{text}' must be at least 1 byte and below 16 EiB"));
    }
    Ok(b as u64)
}

/// A byte count for a message: `88.0 TB`, `512.0 MB`, `900 B` (powers of 1000).
pub fn fmt_bytes(b: f64) -> String {
    const UNITS: [&str; 7] = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    if !b.is_finite() {
        return "more than 1e19 B".into();
    }
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < UNITS.len() {
        v /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{} B", v.round())
    } else if v >= 1000.0 {
        format!("{b:.1e} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// Where the memory limit comes from, for messages: "the memory limit of 8.0 GB (the machine's
/// memory; --max-memory BYTES to change it)".
pub fn memory_limit_text(limit: u64) -> String {
    if memory_is_set() {
        format!("the memory limit --max-memory of {}", fmt_bytes(limit as f64))
    } else {
        format!(
            "the memory limit of {} (the machine's memory; --max-memory BYTES to change it)",
            fmt_bytes(limit as f64)
        )
    }
}

/// A number for a message: `{}` in [1e-4, 1e6), `{:e}` outside (`1e-300`, not 300 digits).
pub fn fmt_num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() || (1e-4..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// `a * b * ...` of sizes, `None` when it overflows `usize`.
pub fn product(factors: &[usize]) -> Option<usize> {
    factors.iter().try_fold(1usize, |acc, &f| acc.checked_mul(f))
}

/// Reads a user's input file (a scene, an experiment, an OBJ mesh) as text, refusing what is not
/// a regular file (a FIFO, `/dev/zero`, a folder: reading those may never end) and files larger
/// than a quarter of the memory limit, read through a bounded reader so that a size the metadata
/// does not tell is bounded too.
pub fn read_input(path: &std::path::Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let file = std::fs::File::open(path)?;
    if !file.metadata()?.is_file() {
        return Err(Error::new(ErrorKind::InvalidInput, "not a regular file"));
    }
    let max = max_memory() / 4;
    let mut text = String::new();
    file.take(max.saturating_add(1)).read_to_string(&mut text)?;
    if text.len() as u64 > max {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!(
                "larger than {}, a quarter of {}",
                fmt_bytes(max as f64),
                memory_limit_text(max_memory())
            ),
        ));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_mem_total_in_bytes() {
        let t = "MemFree: 10 kB\nMemTotal:       16314636 kB\n";
        assert_eq!(mem_total(t), Some(16314636 * 1024));
        assert_eq!(mem_total("nothing"), None);
    }

    #[test]
    fn reads_byte_counts_with_units() {
        assert_eq!(parse_bytes("4000000000").unwrap(), 4_000_000_000);
        assert_eq!(parse_bytes("512M").unwrap(), 512 << 20);
        assert_eq!(parse_bytes("16GiB").unwrap(), 16 << 30);
        assert_eq!(parse_bytes("1.5k").unwrap(), 1536);
        assert!(parse_bytes("-5").is_err());
        assert!(parse_bytes("0").is_err());
        assert!(parse_bytes("12 parsecs").is_err());
        assert!(parse_bytes("1e30").is_err());
    }

    #[test]
    fn formats_byte_counts() {
        assert_eq!(fmt_bytes(900.0), "900 B");
        assert_eq!(fmt_bytes(88e12), "88.0 TB");
        assert_eq!(fmt_bytes(f64::INFINITY), "more than 1e19 B");
    }

    #[test]
    fn products_that_overflow_are_none() {
        assert_eq!(product(&[100_000, 100_000]), Some(10_000_000_000));
        assert_eq!(product(&[1 << 31, 1 << 31, 4]), None);
        assert_eq!(product(&[usize::MAX, 2]), None);
    }
}
