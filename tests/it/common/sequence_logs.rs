//! Reading a sequence's `--log` and comparing frame files: shared by the modules
//! that run sequences (`sequence`, and `cli::farm`'s recipes).

use std::path::Path;

pub fn log_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// (frame, status) of a log's frame lines, in order.
pub fn statuses(lines: &[serde_json::Value]) -> Vec<(u64, String)> {
    lines
        .iter()
        .filter(|l| l.get("frame").is_some())
        .map(|l| (l["frame"].as_u64().unwrap(), l["status"].as_str().unwrap().to_string()))
        .collect()
}

/// Asserts that the files `names` are byte-identical in folders `a` and `b`.
pub fn assert_same_files(a: &Path, b: &Path, names: &[String]) {
    for n in names {
        let (x, y) = (std::fs::read(a.join(n)).unwrap(), std::fs::read(b.join(n)).unwrap());
        assert!(x == y, "{n} differs between {} and {}", a.display(), b.display());
    }
}
