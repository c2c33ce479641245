//! Memory budgets and the process's resident memory.
//!
//! Input: a budget given as a size (`256MiB`, `1G`, `512k`, plain bytes). Output: a
//! [`MemoryBudget`] split into the allotments the out-of-core stages draw from, and
//! [`ResidentMemory`] readings of `/proc/self/status` (total and anonymous) for the
//! stats. Everything that grows with the hair — the sort buffer, record batches in
//! flight, merge read buffers — takes its share of the budget; what the settings
//! size — shadow buffers, generated hair, the plate, the rows in flight — is counted
//! before any work by [`plan`] and refused beyond the budget plus a fixed allowance.

pub mod plan;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Why a size does not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SizeError {
    #[error("`{text}` is not a size (e.g. 256MiB)")]
    NotANumber { text: String },
    #[error("`{text}`: unknown unit `{unit}` (use k, M, G or T)")]
    UnknownUnit { text: String, unit: String },
    /// Below one byte, or beyond 10^18 bytes.
    #[error("`{text}` is not a usable size")]
    OutOfRange { text: String },
}

/// Parses a size: a number with an optional unit (`k`, `M`, `G`, `T`, with or
/// without `i`/`B`; all powers of 1024).
pub fn parse_size(text: &str) -> Result<u64, SizeError> {
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number.parse().map_err(|_| SizeError::NotANumber { text: text.into() })?;
    let scale: f64 = match unit.trim().to_ascii_lowercase().trim_end_matches('b').trim_end_matches('i') {
        "" => 1.0,
        "k" => 1024.0,
        "m" => 1024.0 * 1024.0,
        "g" => 1024.0 * 1024.0 * 1024.0,
        "t" => 1024.0 * 1024.0 * 1024.0 * 1024.0,
        _ => return Err(SizeError::UnknownUnit { text: text.into(), unit: unit.into() }),
    };
    let bytes = value * scale;
    if !(bytes.is_finite() && (1.0..1e18).contains(&bytes)) {
        return Err(SizeError::OutOfRange { text: text.into() });
    }
    Ok(bytes as u64)
}

/// The budget and its split between the stages that grow with the hair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct MemoryBudget {
    pub total: u64,
    /// In-memory sort buffer (records accumulated before a spill).
    pub sort_buffer: u64,
    /// Record batches travelling from the project workers to the sorter.
    pub in_flight: u64,
    /// What reading spilled runs back holds: the runs' block indexes and each
    /// merging worker's decoded block of every run (16 KiB a run).
    pub merge_buffers: u64,
}

/// The default budget: a quarter of physical memory, at most 1 GiB, at least 64 MiB.
pub fn default_budget() -> u64 {
    let physical = physical_memory().unwrap_or(4 << 30);
    (physical / 4).clamp(64 << 20, 1 << 30)
}

fn physical_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    status_field(&text, "MemTotal:")
}

/// The smallest budget a render accepts (1 MiB): the sort needs room for a batch.
pub const MIN_BUDGET: u64 = 1 << 20;

/// A memory budget below [`MIN_BUDGET`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("memory budget of {total} bytes is below the minimum of 1 MiB ({MIN_BUDGET} bytes)")]
pub struct BudgetTooSmall {
    pub total: u64,
}

impl MemoryBudget {
    /// [`MemoryBudget::new`], refusing a total below [`MIN_BUDGET`] with a message
    /// that says the minimum.
    pub fn checked(total: u64) -> Result<MemoryBudget, BudgetTooSmall> {
        if total < MIN_BUDGET {
            return Err(BudgetTooSmall { total });
        }
        Ok(MemoryBudget::new(total))
    }

    /// Splits `total` bytes: three quarters sort buffer, an eighth each for records
    /// in flight and merge buffers. A total below [`MIN_BUDGET`] is raised to it
    /// ([`MemoryBudget::checked`] refuses it instead).
    pub fn new(total: u64) -> MemoryBudget {
        let total = total.max(MIN_BUDGET);
        MemoryBudget { total, sort_buffer: total / 4 * 3, in_flight: total / 8, merge_buffers: total / 8 }
    }
}

fn status_field(text: &str, name: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(name))?;
    let kb: u64 = line[name.len()..].split_whitespace().next()?.parse().ok()?;
    Some(kb * 1024)
}

/// Resident memory of this process, in bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ResidentMemory {
    /// `VmHWM`: peak resident set (file-backed pages of memory-mapped hair included).
    pub peak_total: u64,
    /// The largest `RssAnon` seen while sampling: memory the process allocated.
    pub peak_anonymous: u64,
}

fn read_status() -> Option<(u64, u64)> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    Some((status_field(&text, "VmHWM:")?, status_field(&text, "RssAnon:")?))
}

/// Samples `/proc/self/status` on a thread every few milliseconds until dropped.
pub struct MemorySampler {
    stop: Arc<AtomicBool>,
    peak_anon: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MemorySampler {
    pub fn start() -> MemorySampler {
        let stop = Arc::new(AtomicBool::new(false));
        let peak_anon = Arc::new(AtomicU64::new(0));
        let (s, p) = (stop.clone(), peak_anon.clone());
        let thread = std::thread::spawn(move || {
            while !s.load(Ordering::Relaxed) {
                if let Some((_, anon)) = read_status() {
                    p.fetch_max(anon, Ordering::Relaxed);
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        });
        MemorySampler { stop, peak_anon, thread: Some(thread) }
    }

    /// Stops sampling and returns the peaks.
    pub fn finish(mut self) -> ResidentMemory {
        self.halt();
        let (peak_total, anon) = read_status().unwrap_or((0, 0));
        ResidentMemory { peak_total, peak_anonymous: self.peak_anon.load(Ordering::Relaxed).max(anon) }
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for MemorySampler {
    fn drop(&mut self) {
        self.halt();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("256MiB"), Ok(256 << 20));
        assert_eq!(parse_size("1G"), Ok(1 << 30));
        assert_eq!(parse_size("512k"), Ok(512 << 10));
        assert_eq!(parse_size("1.5M"), Ok(3 << 19));
        assert_eq!(parse_size("4096"), Ok(4096));
        assert_eq!(parse_size("lots"), Err(SizeError::NotANumber { text: "lots".into() }));
        assert_eq!(parse_size("12Q").unwrap_err().to_string(), "`12Q`: unknown unit `Q` (use k, M, G or T)");
        assert_eq!(parse_size("0"), Err(SizeError::OutOfRange { text: "0".into() }));
    }

    #[test]
    fn the_sampler_reads_this_process() {
        let s = MemorySampler::start();
        let m = s.finish();
        assert!(m.peak_total > 0 && m.peak_anonymous > 0);
    }
}
