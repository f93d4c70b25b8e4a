//! Debugging aid for the diagnosis: one generated case, with its replay method,
//! noise floors, the nominal held-out score and every candidate's score alone.
//! `cargo run --release -p server --example diag_case -- gantry 1001 1`

use rt_loop::RigParams;
use server::diagnosis::generator::{generate, Kind};
use server::diagnosis::{diagnose, Options};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let kind = match a.get(1).map(String::as_str) {
        Some("inverted") => Kind::Inverted,
        Some("cart_only") => Kind::CartOnly,
        Some("free_decay") => Kind::FreeDecay,
        _ => Kind::Gantry,
    };
    if a.get(1).map(String::as_str) == Some("batch") {
        let n: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
        return batch(n);
    }
    let seed: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let n: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let case = generate(seed, kind, n);
    println!("truth: {:?}", case.effects);
    if let Ok(dir) = std::env::var("DUMP") {
        let _ = std::fs::write(format!("{dir}/case.csv"), case.recording.csv_string());
        let _ = std::fs::write(format!("{dir}/case.json"), case.recording.sidecar_json());
    }
    let out = match diagnose(
        &case.recording,
        &RigParams::default(),
        &Options::default(),
        &|_, _| {},
    ) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    println!("method: {:?}", out.method);
    for (s, f) in &out.floors {
        println!("floor {}: {:?} total {:.3e}", s.name(), f, f.total());
    }
    for (name, p, score) in &out.ranking {
        println!("{score:9.3}  {name} {p:?}");
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&out.report).unwrap_or_default()
    );
}

/// One line per generated case: truth, nominal score, the best three singles.
fn batch(n: u64) {
    for kind in Kind::ALL {
        for effects in 0..=2 {
            for seed in 0..n {
                let case = generate(1000 + seed, kind, effects);
                let Ok(out) = diagnose(
                    &case.recording,
                    &RigParams::default(),
                    &Options::default(),
                    &|_, _| {},
                ) else {
                    continue;
                };
                let truth: Vec<&str> = case.effects.iter().map(|e| e.effect.as_str()).collect();
                let mut line = format!(
                    "{:<10} {seed} {:?} {:<45}",
                    kind.name(),
                    out.method,
                    format!("{truth:?}")
                );
                for (name, _, score) in out.ranking.iter().take(4) {
                    line += &format!(" {name}={score:.2}");
                }
                let found: Vec<&str> = out
                    .report
                    .diagnosis
                    .iter()
                    .map(|d| d.effect.as_str())
                    .collect();
                line += &format!(" => {found:?}");
                println!("{line}");
            }
        }
    }
}
