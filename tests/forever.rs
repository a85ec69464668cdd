//! Issue 38: runs that never end — an unbounded run stopped the way systemd stops a service,
//! its summary while it runs, systemd's readiness and watchdog — with real processes.

use gcnloc_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A canny pipeline of the bundled summer frames at `rate` frames/s, the source lossless
/// (`--backpressure block`), with `extra` source arguments (`--loop`, `--end N`), written to
/// `dir/p.toml`.
fn paced(ns: &gcnloc_shared::topics::Namespace, dir: &Path, rate: u32, extra: &[&str]) -> PathBuf {
    let summer = format!("nordland:{}", nordland("summer").display());
    let mut args = vec![
        "--dataset".to_string(),
        summer,
        "--rate".into(),
        rate.to_string(),
        "--backpressure".into(),
        "block".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let args: Vec<String> = args.iter().map(|a| format!("{a:?}")).collect();
    let p = dir.join("p.toml");
    std::fs::write(
        &p,
        format!(
            "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [{}]\n",
            ns.as_str(),
            args.join(", ")
        ),
    )
    .unwrap();
    p
}

fn topic_row<'a>(s: &'a Value, name: &str) -> &'a Value {
    summary_row(s, "topics", "topic", name)
}

/// Point 3: SIGTERM is an unbounded run's normal stop. A looping run stopped with SIGTERM
/// after 60 frames stops its source first, lets canny take what it sent, and ends exit 0
/// with the final table and summary (`stopped_by`: SIGTERM, exact: every frame up to the
/// stop arrived once); a finite replay stopped the same way mid-way keeps the README's code
/// for a stopped run, 143.
#[test]
fn sigterm_ends_an_unbounded_run_that_lost_nothing_with_exit_0() {
    for (tag, extra, code) in [
        ("ysigloop", &["--loop", "--end", "40"][..], 0),
        ("ysigfinite", &["--end", "400"][..], 143),
    ] {
        let ns = unique_namespace(tag);
        let dir = temp_dir(tag);
        let p = paced(&ns, &dir, 20, extra);
        let watch = StatsWatch::open(&ns);
        let launcher = launch(&p, &[]);
        watch.wait_for("canny's 60th frame", Duration::from_secs(60), |m| {
            m.service_name() == "canny" && m.processed >= 60
        });
        drop(watch);
        let out = launcher.terminate(Duration::from_secs(60));
        let all = out_text(&out);
        assert_eq!(out.status.code(), Some(code), "{tag}: {all}");
        let s = launch_summary(&p);
        let rgb = topic_row(&s, "frame/rgb");
        if code == 0 {
            assert_eq!(s["outcome"], "exact", "{s}");
            assert_eq!(s["stopped_by"], "SIGTERM", "{s}");
            assert!(u64_of(rgb, "received") >= 60, "{s}");
            assert!(
                all.contains("stopped by SIGTERM, the sources first: every frame arrived once"),
                "{all}"
            );
            for t in ["frame/rgb", "frame/canny"] {
                let row = topic_row(&s, t);
                assert_eq!(
                    (u64_of(row, "lost"), u64_of(row, "duplicates")),
                    (0, 0),
                    "{t}: {s}"
                );
                assert_eq!(u64_of(row, "received"), u64_of(rgb, "received"), "{s}");
            }
        } else {
            assert_eq!(s["outcome"], "stopped", "{s}");
            assert!(s.get("stopped_by").is_none(), "{s}");
        }
        assert_no_shm_left(&ns);
    }
}
