//! `cartpole-lab grade`: the metrics (and, with an assignment, the score) of a
//! recording; or a folder of controller submissions graded on the virtual model.
//!
//! - `grade REC.csv [--assignment A.toml] [--json]`: prints `{"metrics": {...},
//!   "score": {...}}` (no `score` without an assignment).
//! - `grade --batch DIR --assignment A.toml [--json] [--out FILE.csv]`: grades every
//!   `DIR/*.json` submission on all cores with a progress bar, prints a table (or
//!   the rows as JSON) and writes the table as CSV (default `DIR/results.csv`).
//! - `grade --bench N --assignment A.toml [--json]`: grades N generated submissions
//!   and reports the throughput.

use crate::lab::grading::batch::{self, BatchRow, ControllerSubmission, Loaded};
use crate::lab::grading::{grade_recording, Report};
use anyhow::{bail, Context};
use grading::assignment::Assignment;
use indicatif::{ProgressBar, ProgressStyle};
use rt_loop::configuration::Configuration;
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The recording to grade (NAME.csv with the NAME.json sidecar beside it).
    pub recording: Option<PathBuf>,
    /// The assignment (TOML, or JSON by extension) whose criteria score the run.
    #[arg(long)]
    pub assignment: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Grade a folder of submissions (`*.json` controllers) on the virtual model.
    #[arg(long, value_name = "DIR", conflicts_with = "recording")]
    pub batch: Option<PathBuf>,
    /// Where the batch's results table goes (CSV); default `DIR/results.csv`.
    #[arg(long, value_name = "FILE", requires = "batch")]
    pub out: Option<PathBuf>,
    /// Benchmark: grade N generated submissions and report the throughput.
    #[arg(long, value_name = "N", conflicts_with_all = ["recording", "batch"])]
    pub bench: Option<usize>,
    /// Rig parameters (TOML or JSON); the paper's by default.
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let params = match &args.params {
        Some(p) => RigParams::load(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
        None => RigParams::default(),
    };
    let assignment = match &args.assignment {
        Some(p) => Some(Assignment::load(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?),
        None => None,
    };
    if let Some(n) = args.bench {
        let a = assignment.context("--bench needs --assignment")?;
        return bench(&a, &params, n, args.json);
    }
    if let Some(dir) = &args.batch {
        let a = assignment.context("--batch needs --assignment")?;
        return run_batch(&a, &params, dir, args.out.as_deref(), args.json);
    }
    let Some(path) = &args.recording else {
        bail!("give a recording to grade (REC.csv), or --batch DIR, or --bench N");
    };
    let rec = Recording::read(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    let report = grade_recording(&rec, assignment.as_ref(), &params)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.4} {unit}"))
}

fn print_report(r: &Report) {
    let m = &r.metrics;
    println!(
        "{} run, {:.3} s, pendulum measured from {}",
        m.configuration.name(),
        m.run.duration_s,
        m.pendulum_reference
    );
    for s in &m.steps {
        println!(
            "  step at {:7.3} s {:+.4} -> {:+.4} m: settling {}, overshoot {:.2} %, rise {}, steady-state error {:.5} m",
            s.t,
            s.from_m,
            s.to_m,
            opt(s.settling_time_s, "s"),
            s.overshoot_pct,
            opt(s.rise_time_s, "s"),
            s.steady_state_error_m
        );
    }
    let rows = [
        ("settling_time_s", opt(m.settling_time_s, "s")),
        ("overshoot_pct", opt(m.overshoot_pct, "%")),
        ("rise_time_s", opt(m.rise_time_s, "s")),
        ("steady_state_error_m", opt(m.steady_state_error_m, "m")),
        ("pendulum_max_dev_rad", opt(m.pendulum_max_dev_rad, "rad")),
        ("pendulum_rms_dev_rad", opt(m.pendulum_rms_dev_rad, "rad")),
        ("force_rms_n", opt(Some(m.force_rms_n), "N")),
        ("force_peak_n", opt(Some(m.run.force_peak_n), "N")),
        (
            "saturation_fraction",
            opt(Some(m.run.saturation_fraction), ""),
        ),
        ("lqr_cost", opt(m.lqr_cost, "")),
        ("recovery_time_s", opt(m.recovery_time_s, "s")),
        ("time_to_upright_s", opt(m.time_to_upright_s, "s")),
    ];
    for (k, v) in rows {
        println!("  {k:<22} {v}");
    }
    match &m.stop_reason {
        Some(why) => println!(
            "  stopped by the supervisor: {why} at {}",
            opt(m.stop_time_s, "s")
        ),
        None => println!("  not stopped by the supervisor"),
    }
    if let Some(b) = m.stayed_balanced {
        println!("  stayed balanced: {b}");
    }
    if let Some(s) = &r.score {
        println!("score {:.1} / 100", s.total);
        for c in &s.criteria {
            println!(
                "  {:<22} {:>12} score {:.2} x weight {} = {:5.1} points ({})",
                c.metric.as_str(),
                opt(c.value, ""),
                c.score,
                c.weight,
                c.points,
                c.note
            );
        }
    }
}

fn progress(n: usize) -> ProgressBar {
    let pb = ProgressBar::new(n as u64);
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} graded, {per_sec}, eta {eta}")
    {
        pb.set_style(style);
    }
    pb
}

fn run_batch(
    a: &Assignment,
    params: &RigParams,
    dir: &Path,
    out: Option<&Path>,
    json: bool,
) -> anyhow::Result<()> {
    let subs = batch::load_dir(dir)?;
    if subs.is_empty() {
        bail!("{}: no submissions (*.json) in the folder", dir.display());
    }
    let pb = progress(subs.len());
    let rows = batch::grade_all(a, params, &subs, &pb);
    pb.finish_and_clear();
    let out = out.map_or_else(|| dir.join("results.csv"), Path::to_path_buf);
    std::fs::write(&out, results_csv(a, &rows)?)
        .with_context(|| format!("{}: cannot write the results", out.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print_table(a, &rows);
        eprintln!("results written to {}", out.display());
    }
    Ok(())
}

/// The results table: one row per submission; per criterion its value and score.
pub fn results_csv(a: &Assignment, rows: &[BatchRow]) -> anyhow::Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["submission".to_string(), "total".to_string()];
    for c in &a.criteria {
        header.push(c.metric.as_str().to_string());
        header.push(format!("{}_score", c.metric.as_str()));
    }
    header.push("error".into());
    w.write_record(&header)?;
    for r in rows {
        let mut rec = vec![
            r.submission.clone(),
            r.total.map_or(String::new(), |t| format!("{t:.2}")),
        ];
        for i in 0..a.criteria.len() {
            let c = r.graded.as_ref().and_then(|g| g.score.criteria.get(i));
            rec.push(
                c.and_then(|c| c.value)
                    .map_or(String::new(), |v| format!("{v:.6}")),
            );
            rec.push(c.map_or(String::new(), |c| format!("{:.4}", c.score)));
        }
        rec.push(r.error.clone().unwrap_or_default());
        w.write_record(&rec)?;
    }
    Ok(String::from_utf8(w.into_inner()?)?)
}

fn print_table(a: &Assignment, rows: &[BatchRow]) {
    print!("{:<24} {:>7}", "submission", "total");
    for c in &a.criteria {
        print!(" {:>20}", c.metric.as_str());
    }
    println!();
    for r in rows {
        print!(
            "{:<24} {:>7}",
            r.submission,
            r.total.map_or("-".into(), |t| format!("{t:.1}"))
        );
        match (&r.graded, &r.error) {
            (Some(g), _) => {
                for c in &g.score.criteria {
                    print!(" {:>20}", c.value.map_or("-".into(), |v| format!("{v:.4}")));
                }
                println!();
            }
            (None, Some(e)) => println!("  error: {e}"),
            (None, None) => println!(),
        }
    }
}

/// The paper's gains for a configuration: the gantry pole placement, else the
/// inverted LQR (paper-reference.md).
fn paper_gains(c: Configuration) -> [f64; 5] {
    match c {
        Configuration::Gantry | Configuration::CartOnly => [134.67, 45.15, -55.60, 4.09, -146.18],
        Configuration::Inverted | Configuration::SwingUp => [-67.25, -38.33, 95.73, 13.07, 60.94],
    }
}

/// Grade `n` submissions: the paper's gains, each scaled by a deterministic factor
/// in [0.7, 1.3] (some good, some poor, some unstable, as a class would submit).
fn bench(a: &Assignment, params: &RigParams, n: usize, json: bool) -> anyhow::Result<()> {
    let base = paper_gains(a.configuration);
    let subs: Vec<Loaded> = (0..n)
        .map(|i| {
            let mut k = base;
            for (j, kj) in k.iter_mut().enumerate() {
                *kj *= 1.0 + 0.3 * ((i * 7 + j * 3) as f64 * 0.77).sin();
            }
            (format!("bench-{i:04}"), Ok(ControllerSubmission::Gains(k)))
        })
        .collect();
    let pb = progress(n);
    let start = Instant::now();
    let rows = batch::grade_all(a, params, &subs, &pb);
    let secs = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let graded = rows.iter().filter(|r| r.total.is_some()).count();
    let report = serde_json::json!({
        "submissions": n,
        "graded": graded,
        "threads": rayon::current_num_threads(),
        "seconds": secs,
        "submissions_per_s": n as f64 / secs,
        "simulated_s_per_s": n as f64 * a.duration_s / secs,
        "duration_s_each": a.duration_s,
    });
    if json {
        println!("{report}");
    } else {
        println!(
            "graded {n} submissions ({} s each) in {secs:.2} s on {} threads: {:.1} submissions/s",
            a.duration_s,
            rayon::current_num_threads(),
            n as f64 / secs
        );
    }
    Ok(())
}
