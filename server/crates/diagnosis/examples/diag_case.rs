//! Debugging aid for the diagnosis: one generated case, with its replay method,
//! noise floors, the nominal held-out score and every candidate's score alone.
//! `cargo run --release -p diagnosis --example diag_case -- gantry 1001 1`

use diagnosis::generator::{generate, Kind};
use diagnosis::{diagnose, Options};
use rt_loop::RigParams;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let kind = match a.get(1).map(String::as_str) {
        Some("inverted") => Kind::Inverted,
        Some("cart_only") => Kind::CartOnly,
        Some("free_decay") => Kind::FreeDecay,
        Some("cart_forcing") => Kind::CartForcing,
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
    let out = match diagnose(&case.recording, &RigParams::default(), &opts(), &|_, _| {}) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    println!("method: {:?}", out.method);
    truth_score(&case);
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
    let kinds: Vec<Kind> = match std::env::var("DIAG_KINDS").as_deref() {
        Ok("rod") => vec![Kind::Gantry, Kind::Inverted],
        Ok("forcing") => vec![Kind::CartForcing],
        _ => Kind::ALL.to_vec(),
    };
    for kind in kinds {
        for effects in 0..=2 {
            for seed in 0..n {
                let case = generate(1000 + seed, kind, effects);
                let Ok(out) = diagnose(&case.recording, &RigParams::default(), &opts(), &|_, _| {})
                else {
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

fn opts() -> Options {
    let mut o = Options::default();
    if let Some(h) = std::env::var("DIAG_HORIZON")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        o.shooting_horizon_s = h;
    }
    o
}

/// The held-out score and training cost of the true model (what a perfect fit reaches).
fn truth_score(case: &diagnosis::generator::Case) {
    use diagnosis::data::Data;
    use diagnosis::replay::Model;
    use diagnosis::Setup;
    let Ok(data) = Data::new(&case.recording, &RigParams::default()) else {
        return;
    };
    let setup = Setup::new(&data, &opts());
    let prob = setup.problem(&data);
    let model = Model {
        params: data.params.clone(),
        effects: rt_loop::effects::Effects::from_named(&case.effects).unwrap_or_default(),
    };
    let (_, held) = prob.held_out(&model);
    let cost: f64 = prob.residuals(&model).iter().map(|v| v * v).sum();
    let ncost: f64 = prob.residuals(&prob.nominal).iter().map(|v| v * v).sum();
    println!("truth: held-out {held:.3}, train cost {cost:.1} (nominal {ncost:.1})");
}
