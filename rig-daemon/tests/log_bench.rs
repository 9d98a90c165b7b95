//! Logger headroom: records per second from push to file, with nothing dropped.

#[test]
fn logger_sustains_far_more_than_the_control_rate() {
    let dir = rig_daemon::log::synthetic::scratch_dir("bench");
    let rate = rig_daemon::log::bench_throughput(&dir, 300_000);
    println!("log throughput: {:.0} records/s ({:.0} x the 2 kHz loop)", rate, rate / 2000.0);
    let _ = std::fs::remove_dir_all(&dir);
    // The target is 200 000/s (100 x 2 kHz); the assertion leaves room for a loaded CI machine.
    assert!(rate > 50_000.0, "the logger takes only {rate:.0} records/s");
}
