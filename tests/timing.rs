//! The profile's shares on a workload of known split: half its work inside a timed kind, half
//! outside. Ratios of CPU time, so a loaded machine (whose preemptions the timing must leave
//! out) does not move them.

use ovcm::timing::{self as profile, Kind};
use std::hint::black_box;

/// About `n` dependent multiply-adds: the same work inside the timed kind and outside it.
fn busy(n: u64) -> u64 {
    let mut x = black_box(1u64);
    for i in 0..n {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(black_box(i));
    }
    x
}

// One test: the profiler's switches are process-wide.
#[test]
fn timed_share_of_a_known_split() {
    // Calls of a few µs: far longer than a clock read, far shorter than profile::PREEMPTED.
    const CALLS: u64 = 20_000;
    const WORK: u64 = 2_000;
    profile::start(false);
    let mut sink = 0;
    for _ in 0..CALLS {
        sink ^= profile::time(Kind::Mis, || busy(WORK));
        sink ^= busy(WORK);
    }
    black_box(sink);
    let timings = profile::finish_timing();
    let mis = timings.kinds.iter().find(|(k, _)| *k == Kind::Mis).unwrap().1;
    assert_eq!(mis.calls, CALLS);
    let cpu = timings.cpu_seconds.expect("the thread's CPU time (Linux)");
    let share = mis.seconds / cpu;
    assert!((share - 0.5).abs() < 0.06, "timed share {share:.3} of a 0.5 split ({mis:?}, {cpu} s)");
}
