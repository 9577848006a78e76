//! What the three nodes share: the clock (CLOCK_MONOTONIC, the one skybus and Copper's runs are
//! measured with, comparable across processes) and the results file.

/// CLOCK_MONOTONIC, ns.
pub fn now_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// Message layout (64 bytes): seq, the source's stamp, the filter's stamp, padding.
pub const SEQ: usize = 0;
pub const SRC_NS: usize = 8;
pub const FILTER_NS: usize = 16;

pub fn word(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// Writes `{"name": [ns, …], …}` to `$BENCH_OUT/<node>.json`: the raw samples, for the bench to
/// take percentiles of.
pub fn write_samples(node: &str, series: &[(&str, &[u64])], extra: &[(&str, u64)]) {
    let Ok(dir) = std::env::var("BENCH_OUT") else {
        return;
    };
    let mut s = String::from("{");
    for (i, (name, v)) in series.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&format!("\"{name}\":["));
        s.push_str(
            &v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(","),
        );
        s.push(']');
    }
    for (name, v) in extra {
        s.push_str(&format!(",\"{name}\":{v}"));
    }
    s.push('}');
    let _ = std::fs::write(format!("{dir}/{node}.json"), s);
}
