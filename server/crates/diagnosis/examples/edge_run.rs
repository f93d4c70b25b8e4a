//! Debugging aid: diagnose edge-set recordings (`tests/data/edge`), write each
//! report to `OUT/NAME.report.json` (with the key and sidecar copied beside it, for
//! `score_diagnosis.py OUT NAME...`) and print the candidate ranking and wall time.
//! `cargo run --release -p diagnosis --example edge_run -- OUT [NAME...]`
//! (`DIR=...` reads another folder, `DIAG_RAW=1` fits on the raw 0.25 s shooting
//! instead of the refined horizons, `DIAG_SUBSTEPS=n` sets the replays' RK4 substeps).

use diagnosis::{diagnose, Options};
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::path::PathBuf;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(a.get(1).cloned().unwrap_or_else(|| "/tmp/edge".into()));
    let dir = std::env::var("DIR").map(PathBuf::from).unwrap_or_else(|_| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../tests/data/edge")
    });
    let mut names: Vec<String> = a.iter().skip(2).cloned().collect();
    if names.is_empty() {
        let mut all: Vec<String> = std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let n = e.file_name().to_string_lossy().to_string();
                n.strip_suffix(".csv.gz").map(str::to_string)
            })
            .collect();
        all.sort();
        names = all;
    }
    for name in names {
        let side = std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap_or_default();
        let rec = match std::fs::File::open(dir.join(format!("{name}.csv.gz"))) {
            Ok(gz) => Recording::from_reader(&side, flate2::read::GzDecoder::new(gz), &name),
            Err(_) => match std::fs::File::open(dir.join(format!("{name}.csv"))) {
                Ok(f) => Recording::from_reader(&side, f, &name),
                Err(_) => continue,
            },
        };
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                eprintln!("{name}: {e}");
                continue;
            }
        };
        let t0 = Instant::now();
        let opts = Options {
            refined_horizons: !std::env::var("DIAG_RAW").is_ok_and(|v| v == "1"),
            substeps: std::env::var("DIAG_SUBSTEPS")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(Options::default().substeps),
            ..Options::default()
        };
        let o = match diagnose(&rec, &RigParams::default(), &opts, &|_, _| {}) {
            Ok(o) => o,
            Err(e) => {
                eprintln!("{name}: {e}");
                continue;
            }
        };
        let wall = t0.elapsed().as_secs_f64();
        for f in ["json", "answer.json"] {
            let _ = std::fs::copy(
                dir.join(format!("{name}.{f}")),
                out.join(format!("{name}.{f}")),
            );
        }
        let _ = std::fs::write(
            out.join(format!("{name}.report.json")),
            serde_json::to_string_pretty(&o.report).unwrap_or_default(),
        );
        let key =
            std::fs::read_to_string(dir.join(format!("{name}.answer.json"))).unwrap_or_default();
        let key: serde_json::Value = serde_json::from_str(&key).unwrap_or_default();
        println!(
            "== {name} ({wall:.1} s, {} evals, {:?}) truth {} verdict {:?}",
            o.evaluations, o.method, key["effects"], o.report.verdict
        );
        for f in &o.report.diagnosis {
            println!(
                "   found {} {:?} improvement {}",
                f.effect, f.parameters, f.improvement
            );
        }
        println!(
            "   fit {:?} -> {:?}",
            o.report.fit.before, o.report.fit.after
        );
        for (n, p, s) in o.ranking.iter() {
            println!("   {s:8.3} {n} {p:?}");
        }
    }
}
