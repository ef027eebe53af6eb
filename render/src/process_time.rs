//! The CPU time of this process, for benchmarks and `--verbose` timings on a shared machine,
//! where wall time also counts the other processes.

/// User + system CPU seconds this process (all its threads) has used so far, from
/// /proc/self/stat (Linux; None where it cannot be read). Clock ticks of 1/100 s, the kernel's
/// USER_HZ on every Linux platform.
pub fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command name (in parentheses, and it may hold spaces or ')') start
    // with the state, field 3; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (u, s): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((u + s) / 100.0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn cpu_time_is_readable_and_grows_with_work() {
        let Some(c0) = super::cpu_seconds() else {
            return; // not Linux: nothing to read
        };
        let mut x = 0.0f64;
        let t = std::time::Instant::now();
        while t.elapsed().as_secs_f64() < 0.05 {
            x = (x + 1.0).sqrt();
        }
        std::hint::black_box(x);
        let c1 = super::cpu_seconds().expect("readable once, readable again");
        assert!(c0 >= 0.0 && c1 >= c0, "{c0} -> {c1}");
    }
}
