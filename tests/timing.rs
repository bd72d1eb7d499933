//! The profile's shares on workloads of known split: half their work inside a timed kind, half
//! outside. Ratios of CPU time, so a loaded machine (whose preemptions the timing must leave
//! out) does not move them.

use ovcm::timing::{self, Kind};
use std::hint::black_box;

/// About `n` dependent multiply-adds: the same work inside the timed kind and outside it.
fn busy(n: u64) -> u64 {
    let mut x = black_box(1u64);
    for i in 0..n {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(black_box(i));
    }
    x
}

/// The timed kind's share of the thread's CPU time, `calls` calls of `busy(work)` timed, as
/// many not.
fn timed_share(calls: u64, work: u64) -> f64 {
    timing::start(false);
    let mut sink = 0;
    for _ in 0..calls {
        sink ^= timing::time(Kind::Mis, || busy(work));
        sink ^= busy(work);
    }
    black_box(sink);
    let timings = timing::finish_timing();
    let mis = timings.kinds.iter().find(|(k, _)| *k == Kind::Mis).unwrap().1;
    assert_eq!(mis.calls, calls);
    mis.seconds / timings.cpu_seconds.expect("the thread's CPU time (Linux)")
}

// One test: the profiler's switches are process-wide.
#[test]
fn timed_share_of_a_known_split() {
    // Calls of a few µs: far longer than a clock read, far shorter than timing::PREEMPTED.
    let long = timed_share(20_000, 2_000);
    assert!((long - 0.5).abs() < 0.05, "timed share {long:.3} of a 0.5 split, long calls");
    // Calls of about 20 ns (a ray query takes 50-100): the clock's cost and its ordering matter as
    // much as the calls (subtracting only an empty pair's cost gave 0.80-0.90 of this split;
    // calibrated, 0.41-0.45). The hook of every untimed call is in the thread's time but in
    // no timed call, so the share comes out under 0.5 on an idle machine. Under load (three
    // busy threads on two cores) it was 0.54-0.59 in 2 of 20 runs: other processes' cache and
    // branch-predictor pollution lengthens the timed calls more than the clock's calibration,
    // made once, accounts for. The bound still fails the uncalibrated clock's 0.80-0.90.
    let short = timed_share(1_000_000, 30);
    assert!((short - 0.45).abs() < 0.2, "timed share {short:.3} of a 0.5 split, short calls");
}
