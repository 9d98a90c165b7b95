//! The loop does not feel the control socket's clients: two runs of the same config in this test,
//! one without clients and one with a silent client, a client dribbling a byte every 10 ms, oversize
//! lines, malformed requests and a burst of 10 000 requests. Both summaries' overrun counts and
//! latency percentiles are printed side by side; the test fails only on a gross difference (this
//! machine is shared and noisy: the figures, not the bounds, are the measurement).

mod common;

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::time::Duration;

use common::{ask, temp_dir};

/// Run 4 s; with `clients`, poke the socket meanwhile. The summary JSON.
fn run(name: &str, clients: bool) -> serde_json::Value {
    let dir = temp_dir(name);
    let (cfg, sock) = common::config(&dir, 4.0, "");
    let summary = dir.join("summary.json");
    let child = common::start(&cfg, &sock, &["--summary-json", summary.to_str().unwrap()]);
    if clients {
        let _silent = UnixStream::connect(&sock).unwrap();
        let dribble = std::thread::spawn({
            let sock = sock.clone();
            move || {
                let mut s = UnixStream::connect(&sock).unwrap();
                for b in br#"{"cmd":"status"}"#.iter().cycle().take(250) {
                    if s.write_all(&[*b]).is_err() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        });
        for _ in 0..20 {
            let mut big = UnixStream::connect(&sock).unwrap();
            let _ = big.write_all(&vec![b'{'; 40_000]);
            assert_eq!(ask(&sock, "{not json")["ok"], false);
        }
        let s = UnixStream::connect(&sock).unwrap();
        let mut reader = BufReader::new(s.try_clone().unwrap());
        let mut w = s.try_clone().unwrap();
        let writer = std::thread::spawn(move || {
            for i in 0..10_000 {
                let line =
                    if i % 2 == 0 { r#"{"cmd":"status"}"# } else { r#"{"cmd":"set-param","name":"beta","value":7}"# };
                writeln!(w, "{line}").unwrap();
            }
        });
        let mut line = String::new();
        for i in 0..10_000 {
            line.clear();
            reader.read_line(&mut line).unwrap();
            let want = if i % 2 == 0 { "\"ok\":true" } else { "\"ok\":false" };
            assert!(line.contains(want), "reply {i}: {line}");
        }
        writer.join().unwrap();
        dribble.join().unwrap();
    }
    common::finish(child);
    serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap()
}

#[test]
fn clients_cost_the_loop_nothing_measurable() {
    let quiet = run("quiet", false);
    let busy = run("busy", true);
    let row = |s: &serde_json::Value| {
        (
            s["overruns"].as_u64().unwrap(),
            s["latency_us"]["p99"].as_f64().unwrap(),
            s["latency_us"]["max"].as_f64().unwrap(),
            s["exec_us"]["p99"].as_f64().unwrap(),
        )
    };
    let (q, b) = (row(&quiet), row(&busy));
    println!("without clients: {} overruns, latency p99 {:.1} us max {:.1} us, exec p99 {:.1} us", q.0, q.1, q.2, q.3);
    println!("with clients:    {} overruns, latency p99 {:.1} us max {:.1} us, exec p99 {:.1} us", b.0, b.1, b.2, b.3);
    assert_eq!(busy["deadlines"], quiet["deadlines"], "both ran 4 s of deadlines");
    // Gross differences only: ten more overruns, or a p99 latency worse by 1 ms and 5x.
    assert!(b.0 <= q.0 + 10, "overruns {} with clients vs {} without", b.0, q.0);
    assert!(b.1 <= (5.0 * q.1).max(q.1 + 1000.0), "latency p99 {} us with clients vs {} us without", b.1, q.1);
}
