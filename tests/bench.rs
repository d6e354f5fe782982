//! `pointwise bench latency` end to end: a short run with the real echo child
//! and the real controller, and the stable names of `latency.json`.

mod common;

use common::*;
use std::process::Command;

/// The percentile object every figure is: p50 <= p90 <= p99 <= p999 <= max.
fn assert_percentiles(name: &str, v: &serde_json::Value, min_count: u64) {
    let get = |k: &str| {
        v[k].as_f64()
            .unwrap_or_else(|| panic!("{name}.{k} missing in {v}"))
    };
    let (p50, p90, p99, p999, max) = (get("p50"), get("p90"), get("p99"), get("p999"), get("max"));
    assert!(
        p50 <= p90 && p90 <= p99 && p99 <= p999 && p999 <= max,
        "{name}: {v}"
    );
    let count = v["count"].as_u64().unwrap();
    assert!(count >= min_count, "{name}: {count} samples, {v}");
}

#[test]
fn a_short_latency_run_writes_every_figure_under_its_stable_name() {
    let _turn = take_turn();
    let env = TestEnv::new("bench");
    let out = env.path("bench");
    let output = Command::new(pointwise_bin())
        .args(["bench", "latency", "--duration", "0.3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_success("pointwise bench latency", &output);
    let stdout = String::from_utf8_lossy(&output.stdout);
    for line in [
        "raw rtt, event",
        "loop rtt, event",
        "loop rtt, event, N=7",
        "loop rtt, busy-poll, N=7",
        "ratio loop N=7/raw",
        "ratio loop N=7/loop N=2",
        "controller N=7: overruns",
        "stalls of a pinned",
        "target ",
    ] {
        assert!(stdout.contains(line), "no '{line}' in:\n{stdout}");
    }

    let r = read_json(&out.join("latency.json"));
    assert_eq!(r["duration_s"].as_f64(), Some(0.3));
    assert_eq!(r["rate_hz"].as_f64(), Some(1000.0));
    assert!(r["sched_fifo"].is_boolean());
    assert!(r["overruns"].is_u64() && r["stale_states"].is_u64(), "{r}");
    // 300 periods per phase; a loaded machine may lose some answers.
    for key in [
        "raw_rtt_ns",
        "loop_rtt_ns",
        "wakeup_lateness_ns",
        "period_error_ns",
    ] {
        assert_percentiles(key, &r[key], 150);
    }
    for law in ["rmac", "pointwise-optimal", "pd-optimal", "mpc"] {
        // Five offline paper runs of 1983 steps each.
        assert_percentiles(law, &r["law_compute_ns"][law], 5 * 1983);
    }
    // The N-joint laws: each at N = 2 (SCARA chain) and N = 7 (Panda), five
    // closed-loop runs of 1982 or 1257 cycles.
    let arm = r["arm_law_compute"].as_array().unwrap();
    for joints in [2, 7] {
        for law in ["rmac", "pointwise-optimal", "pd-optimal", "mpc"] {
            let f = arm
                .iter()
                .find(|f| f["joints"] == joints && f["law"] == law)
                .unwrap_or_else(|| panic!("no N = {joints} {law} in {arm:?}"));
            let cycles = if joints == 2 { 1982 } else { 1257 };
            assert_percentiles(law, &f["compute_ns"], 5 * cycles);
        }
    }
    assert!(
        stdout.contains("arm N=7 tip-position pd-optimal"),
        "{stdout}"
    );
    for variant in ["sleep-only", "sleep-then-spin"] {
        assert_percentiles(variant, &r["period_error_variants_ns"][variant], 150);
    }
    let stalls = &r["platform_stalls"];
    assert_eq!(stalls["core"].as_u64(), Some(1));
    assert!(stalls["spun_ns"].as_u64().unwrap() > 0, "{stalls}");
    // Every stall counted; the lengths of up to 8 per period kept.
    let (kept, counted) = (
        stalls["gap_ns"]["count"].as_u64().unwrap(),
        stalls["gaps_over_10us"].as_u64().unwrap(),
    );
    assert_eq!(kept, counted.min(8 * 300), "{stalls}");
    // The loop at N = 7 (the Panda against the real controller), both waits.
    for key in [
        "loop_rtt_n7_ns",
        "loop_rtt_n7_busy_poll_ns",
        "controller_compute_n7_ns",
    ] {
        assert_percentiles(key, &r[key], 150);
    }
    assert!(
        r["overruns_n7"].is_u64() && r["stale_states_n7"].is_u64(),
        "{r}"
    );
    // Every one of the two phases' 300 requests is answered or counted lost,
    // and few are lost.
    let lost7 = r["lost_answers_n7"].as_u64().unwrap();
    let answered7: u64 = ["loop_rtt_n7_ns", "loop_rtt_n7_busy_poll_ns"]
        .iter()
        .map(|k| r[*k]["count"].as_u64().unwrap())
        .sum();
    assert_eq!(answered7 + lost7, 2 * 300, "{r}");
    assert!(lost7 <= 60, "{lost7} of 600 N = 7 answers lost");
    let ratios = &r["ratios"];
    for key in [
        "loop_n7_over_raw_p50",
        "loop_n7_over_raw_p99",
        "loop_n7_over_loop_p50",
        "loop_n7_over_loop_p99",
    ] {
        let v = ratios[key].as_f64().unwrap_or(f64::NAN);
        assert!(v.is_finite() && v > 0.0, "ratios.{key} = {v}: {ratios}");
    }
    let targets = r["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 11);
    assert!(targets.iter().all(|t| t["met"].is_boolean()));
    for name in [
        "loop p50 <= raw p50 + 2 us + law p50 (event, N = 7)",
        "loop p99 <= 2 x raw p99 + law p99 (event, N = 7)",
        "zero deadline misses (controller overruns, event loop, N = 7)",
    ] {
        assert!(
            targets.iter().any(|t| t["name"] == name),
            "no target '{name}' in {targets:?}"
        );
        assert!(stdout.contains(&format!("target {name}: ")), "{stdout}");
    }

    for csv in [
        "histogram_raw_rtt.csv",
        "histogram_loop_rtt.csv",
        "histogram_loop_rtt_n7.csv",
        "histogram_loop_rtt_n7_busy_poll.csv",
    ] {
        let text = std::fs::read_to_string(out.join(csv)).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("bucket_ns,count"));
        let total: u64 = lines
            .map(|l| l.split(',').nth(1).unwrap().parse::<u64>().unwrap())
            .sum();
        assert!(total >= 150, "{csv}: {total} samples");
    }
    // The loop histogram holds every sample up to the slowest, no overflow
    // bucket: its buckets add up to the report's count, and the last one is
    // the maximum's (within the HDR histogram's 0.1 %).
    let text = std::fs::read_to_string(out.join("histogram_loop_rtt.csv")).unwrap();
    let buckets: Vec<(u64, u64)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let (b, n) = l.split_once(',').unwrap();
            (b.parse().unwrap(), n.parse().unwrap())
        })
        .collect();
    let loop_rtt = &r["loop_rtt_ns"];
    assert_eq!(
        buckets.iter().map(|b| b.1).sum::<u64>(),
        loop_rtt["count"].as_u64().unwrap()
    );
    let max = loop_rtt["max"].as_f64().unwrap();
    let last = buckets.last().unwrap().0 as f64;
    assert!(
        last <= max && max < (last + 1000.0) * 1.001,
        "last bucket {last} ns, max {max} ns"
    );
    let samples = std::fs::read_to_string(out.join("samples_loop_rtt.csv")).unwrap();
    assert_eq!(samples.lines().next(), Some("rtt_ns"));
    assert_eq!(
        samples.lines().count() as u64 - 1,
        loop_rtt["count"].as_u64().unwrap()
    );

    let png = std::fs::read(out.join("latency_histogram.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    let svg = std::fs::read_to_string(out.join("latency_histogram.svg")).unwrap();
    assert!(svg.contains("<title>p99 "), "the bench's figure marks p99");

    // `plot --latency` takes the bench's own report and its samples file.
    for (input, marks_percentiles) in [("latency.json", true), ("samples_loop_rtt.csv", true)] {
        let figs = env.path(&format!("figs-{input}"));
        let plotted = Command::new(pointwise_bin())
            .arg("plot")
            .arg(&out)
            .arg("--out")
            .arg(&figs)
            .arg("--latency")
            .arg(out.join(input))
            .output()
            .unwrap();
        assert_success(&format!("plot --latency {input}"), &plotted);
        let svg = std::fs::read_to_string(figs.join("latency_histogram.svg")).unwrap();
        assert!(
            svg.contains(&format!("({input}")),
            "titled by its source: {input}"
        );
        assert_eq!(svg.contains("<title>p50 "), marks_percentiles, "{input}");
        assert!(figs.join("latency_histogram.png").is_file());
    }
}

#[test]
fn bad_bench_arguments_give_one_error_line() {
    for (args, needle) in [
        (vec!["--duration", "0"], "--duration"),
        (vec!["--duration", "nan"], "--duration"),
        (vec!["--rate", "0"], "--rate"),
        (vec!["--rate", "50000"], "--rate"),
        (vec!["--duration", "1e300"], "--duration"),
        (vec!["--duration", "1e12"], "--duration"),
        (vec!["--duration", "-5"], "--duration"),
    ] {
        let out = Command::new(pointwise_bin())
            .args(["bench", "latency"])
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: a usage error");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

#[test]
fn an_unwritable_out_directory_is_refused_before_anything_is_measured() {
    let env = TestEnv::new("bench-out");
    // A directory cannot be made below a regular file.
    let file = env.path("not-a-directory");
    std::fs::write(&file, b"").unwrap();
    let out = Command::new(pointwise_bin())
        .args(["bench", "latency", "--duration", "30", "--out"])
        .arg(file.join("bench"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("cannot write"), "{stderr}");
    // Refused before the first phase began: no progress line, no figures.
    assert!(!stderr.contains("phases"), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).is_empty());
}
