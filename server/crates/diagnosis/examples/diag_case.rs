//! Debugging aid for the diagnosis: one generated case, with its replay method,
//! noise floors, the nominal held-out score and every candidate's score alone.
//! `cargo run --release -p diagnosis --example diag_case -- gantry 1001 1` (`NUISANCE=1`
//! for the truth with its nuisance, `NUISANCE=pv` for its parameters and velocity
//! estimate only)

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
        Some("heavy_axis") => Kind::HeavyAxis,
        _ => Kind::Gantry,
    };
    if a.get(1).map(String::as_str) == Some("file") {
        return file(a.get(2).map(String::as_str).unwrap_or(""));
    }
    if a.get(1).map(String::as_str) == Some("batch") {
        let n: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
        return batch(n);
    }
    let seed: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let n: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    // NUISANCE=1: the truth with its nuisance (the benchmark's `--nuisance with`).
    let case = diagnosis::generator::generate_with(
        seed,
        kind,
        diagnosis::generator::Spec {
            effects: n,
            extra: false,
            nuisance: nuisance_of(std::env::var("NUISANCE").unwrap_or_default().as_str()),
        },
    );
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

/// `NUISANCE`: `1` the whole nuisance; else the letters of the parts kept
/// (`p`arameters, `i`ntegrator, `n`oise, `j`itter, `v`elocity); unset none.
fn nuisance_of(v: &str) -> diagnosis::generator::Nuisance {
    use diagnosis::generator::{Nuisance, Part};
    if v == "1" {
        return Nuisance::TYPICAL;
    }
    Nuisance::TYPICAL.only(|part| {
        let letter = match part {
            Part::Parameters => 'p',
            Part::Integrator => 'i',
            Part::Noise => 'n',
            Part::Jitter => 'j',
            Part::Velocity => 'v',
        };
        v.contains(letter)
    })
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
    let mut o = Options {
        refined_horizons: std::env::var("DIAG_REFINED").is_ok_and(|v| v == "1"),
        ..Options::default()
    };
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
    let (_, held, _) = prob.held_out(&model);
    let cost: f64 = prob.residuals(&model).iter().map(|v| v * v).sum();
    let ncost: f64 = prob.residuals(&prob.nominal).iter().map(|v| v * v).sum();
    println!("truth: held-out {held:.3}, train cost {cost:.1} (nominal {ncost:.1})");
}

/// Per horizon of the problem: the held-out RMS of the declared and the true model
/// with the nuisance fitted on the training part (as the search scores), at zero,
/// and fitted on the held-out part; the fitted nuisances (tolerance units); and
/// each segment's RMS (`SEGS=1`; `TRACE_AT=t` also prints the refined replays'
/// errors over the segment starting at `t` s).
fn segments(
    data: &diagnosis::data::Data,
    setup: &diagnosis::Setup,
    prob: &diagnosis::select::Problem,
    nominal: &diagnosis::replay::Model,
    truth: &diagnosis::replay::Model,
) {
    use diagnosis::replay::predict;
    let trace_at: Option<f64> = std::env::var("TRACE_AT").ok().and_then(|v| v.parse().ok());
    for h in &prob.horizons {
        let (pn, pt) = (
            predict(data, nominal, h.method, 0..data.len(), setup.opts),
            predict(data, truth, h.method, 0..data.len(), setup.opts),
        );
        let (train, held) = (prob.train.clone(), prob.held.clone());
        println!("horizon {} closed {}", h.samples, h.closed());
        for (name, p) in [("nominal", &pn), ("truth", &pt)] {
            let nu_train = h.nuisance(data, p, train.clone());
            let nu_held = h.nuisance(data, p, held.clone());
            let zero = nalgebra::DVector::<f64>::zeros(nu_train.len());
            let e = |nu: &nalgebra::DVector<f64>| -> String {
                h.rms_with(data, p, held.clone(), nu)
                    .iter()
                    .map(|v| format!("{v:.2e}"))
                    .collect::<Vec<_>>()
                    .join("/")
            };
            println!(
                "   {name:<8} held x/theta: nu=train {} nu=0 {} nu=held {}",
                e(&nu_train),
                e(&zero),
                e(&nu_held)
            );
            println!(
                "   {name:<8} nu train {:.2?} held {:.2?}",
                nu_train.as_slice(),
                nu_held.as_slice()
            );
        }
        if let Some(at) = trace_at {
            let (rn, rt) = (h.refined(data, &pn), h.refined(data, &pt));
            let k0 = (at / data.dt) as usize;
            let end = (k0 + h.samples).min(data.len());
            for k in (k0..end).step_by((h.samples / 40).max(1)) {
                println!(
                    "    t {:.3} x {:.3e} nominal {:+.1e} truth {:+.1e} u {:.3}",
                    k as f64 * data.dt,
                    data.x[k],
                    rn[0][k] - data.x[k],
                    rt[0][k] - data.x[k],
                    data.u[k]
                );
            }
        }
        let nu_n = h.nuisance(data, &pn, train.clone());
        let nu_t = h.nuisance(data, &pt, train.clone());
        for st in h.starts() {
            let r = st..(st + h.samples).min(data.len());
            let a = h.rms_with(data, &pn, r.clone(), &nu_n);
            let b = h.rms_with(data, &pt, r, &nu_t);
            let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
            println!(
                "  seg {:6.2} s nominal x {:.2e} th {:.2e}  truth x {:.2e} th {:.2e} {}",
                st as f64 * data.dt,
                at(&a, 0),
                at(&a, 1),
                at(&b, 0),
                at(&b, 1),
                if st >= held.start { "held" } else { "" }
            );
        }
    }
}

/// A recording on disk (REC.csv with REC.json, and REC.answer.json when there is
/// one): every horizon of the ladder with its floor's parts, the declared model's
/// and (with an answer) the true model's held-out score on it, and the true model's
/// without each of its effects in turn (what that effect adds there).
fn file(path: &str) {
    use diagnosis::data::Data;
    use diagnosis::replay::{predict, Model};
    use diagnosis::Setup;
    let rec = match rt_loop::recording::Recording::read(std::path::Path::new(path)) {
        Ok(r) => r,
        Err(e) => return eprintln!("{e}"),
    };
    let Ok(data) = Data::new(&rec, &RigParams::default()) else {
        return;
    };
    let truth: Vec<rt_loop::effects::NamedEffect> = std::fs::read_to_string(
        path.replace(".csv.gz", ".csv")
            .replace(".csv", ".answer.json"),
    )
    .ok()
    .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    .and_then(|v| serde_json::from_value(v["effects"].clone()).ok())
    .unwrap_or_default();
    let setup = Setup::new(&data, &opts());
    let nominal = diagnosis::nominal_model(&data);
    let true_model = Model {
        params: data.params.clone(),
        effects: rt_loop::effects::Effects::from_named(&truth).unwrap_or_default(),
    };
    println!("truth {truth:?}");
    {
        let prob = setup.problem(&data);
        let show = |name: &str, m: &Model| {
            let (held, score, per) = prob.held_out(m);
            let cost: f64 = prob.residuals(m).iter().map(|v| v * v).sum();
            println!("  {name:<22} held {score:7.3} train {cost:10.1} {held:?} per {per:?}");
        };
        println!(
            "problem horizons {:?}",
            prob.horizons.iter().map(|h| h.samples).collect::<Vec<_>>()
        );
        show("nominal", &nominal);
        show("truth", &true_model);
        if std::env::var("SEGS").is_ok() {
            segments(&data, &setup, &prob, &nominal, &true_model);
        }
        if let Ok(sweep) = std::env::var("SWEEP") {
            // SWEEP=effect:param:v1,v2,...
            let parts: Vec<&str> = sweep.split(':').collect();
            if parts.len() == 3 {
                for v in parts[2].split(',').filter_map(|v| v.parse::<f64>().ok()) {
                    let e = rt_loop::effects::NamedEffect {
                        effect: parts[0].to_string(),
                        parameters: [(parts[1].to_string(), v)].into_iter().collect(),
                    };
                    let m = Model {
                        params: data.params.clone(),
                        effects: rt_loop::effects::Effects::from_named(&[e]).unwrap_or_default(),
                    };
                    show(&format!("{}={v}", parts[1]), &m);
                }
            }
        }
    }
    let (hs, split) = diagnosis::horizons::ladder(&data, opts().train_fraction);
    let stride = (split / opts().points_per_signal.max(1)).max(1);
    let held = split..data.len();
    for &hn in &hs {
        let h = &diagnosis::horizons::Horizon::new(&data, &nominal, hn, split, stride, setup.opts);
        let score = |m: &Model| {
            let p = predict(&data, m, h.method, held.clone(), setup.opts);
            let e = h.rms_per_signal(&data, &p, held.clone());
            e.iter()
                .zip(&h.floors)
                .map(|(e, (_, f))| format!("{:.2}", e / f))
                .collect::<Vec<_>>()
                .join("/")
        };
        let parts: Vec<String> = h
            .parts
            .iter()
            .map(|(s, p)| {
                format!(
                    "{}[{:.2e} {:.2e} {:.2e} {:.2e}]",
                    s.name(),
                    p[0],
                    p[1],
                    p[2],
                    p[3]
                )
            })
            .collect();
        println!(
            "h {:.3} s train {:.2}  held nominal {}  truth {}  {}",
            h.samples as f64 * data.dt,
            h.nominal_train,
            score(&nominal),
            score(&true_model),
            parts.join(" ")
        );
        for (e, rest) in truth
            .iter()
            .zip(diagnosis::generator::each_left_out(&truth))
        {
            let m = Model {
                params: data.params.clone(),
                effects: rt_loop::effects::Effects::from_named(&rest).unwrap_or_default(),
            };
            println!("      without {}: {}", e.effect, score(&m));
        }
    }
}
