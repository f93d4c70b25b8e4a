//! `cartpole-lab bench`: the simulator's speed and the integrator's convergence.
//!
//! - `bench sim --json`: the paper's gantry experiment (Fig. 9: pole placement
//!   K, 5 cm square wave, period 8 s) at full fidelity (friction, quantisation,
//!   estimator, 2 kHz controller), timed on one core; then the same run many times
//!   over all cores for the batch throughput.
//! - `bench convergence --json`: the substep study that chose the integrator step:
//!   each substep count against a run 10x finer.

use rayon::prelude::*;
use rt_loop::reference::Reference;
use rt_loop::sim::{simulate, Experiment};
use rt_loop::{Configuration, RigParams};
use serde_json::json;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Real-time factor of the full-fidelity closed-loop simulation.
    Sim {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 16.0)]
        duration: f64,
        /// Runs for the all-core batch throughput.
        #[arg(long, default_value_t = 64)]
        batch: usize,
    },
    /// The server at a semester's size: every list endpoint, the gradebook, logins
    /// at once, a recording download, queued virtual jobs' memory, storage.
    Scale(super::bench_scale::Args),
    /// Rigs on other machines: simulated rig agents running jobs back to back, with
    /// WebSocket viewers: frames per viewer, agent-to-viewer latency, loop overruns,
    /// the server's CPU and memory.
    Agents(super::bench_agents::Args),
    /// Convergence of the fixed-step integrator against a 10x finer run.
    Convergence {
        #[arg(long)]
        json: bool,
    },
}

/// Paper's gantry pole-placement gains (section V.B).
pub const PAPER_GANTRY_K: [f64; 5] = [134.67, 45.15, -55.60, 4.09, -146.18];
/// Paper's inverted LQR gains (section V.C).
pub const PAPER_INVERTED_K: [f64; 5] = [-67.25, -38.33, 95.73, 13.07, 60.94];

fn gantry(duration: f64) -> Experiment {
    Experiment::state_feedback(
        RigParams::default(),
        Configuration::Gantry,
        PAPER_GANTRY_K,
        Reference::Square {
            amplitude: 0.05,
            period: 8.0,
        },
        duration,
    )
}

fn inverted(duration: f64) -> Experiment {
    Experiment::state_feedback(
        RigParams::default(),
        Configuration::Inverted,
        PAPER_INVERTED_K,
        Reference::Square {
            amplitude: 0.03,
            period: 10.0,
        },
        duration,
    )
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.what {
        What::Sim {
            json,
            duration,
            batch,
        } => bench_sim(json, duration, batch),
        What::Convergence { json } => convergence(json),
        What::Scale(a) => super::bench_scale::run(a),
        What::Agents(a) => super::bench_agents::run(a),
    }
}

fn bench_sim(json_out: bool, duration: f64, batch: usize) -> anyhow::Result<()> {
    if !(duration.is_finite() && duration > 0.0) {
        anyhow::bail!("--duration must be positive");
    }
    let exp = gantry(duration);
    // Warm up, then take the best of several single-core runs.
    let _ = simulate(&exp);
    let mut best = f64::INFINITY;
    let mut best_cpu = f64::INFINITY;
    for _ in 0..5 {
        let c0 = thread_cpu_s();
        let t0 = Instant::now();
        let r = simulate(&exp);
        std::hint::black_box(&r);
        best = best.min(t0.elapsed().as_secs_f64());
        best_cpu = best_cpu.min(thread_cpu_s() - c0);
    }
    let rtf = duration / best;
    let t0 = Instant::now();
    let n: usize = (0..batch)
        .into_par_iter()
        .map(|_| simulate(&exp).recording.len())
        .sum();
    let wall = t0.elapsed().as_secs_f64();
    let threads = rayon::current_num_threads();
    let out = json!({
        "experiment": "gantry pole placement, 5 cm square, period 8 s",
        "simulated_s": duration,
        "wall_s": best,
        "realtime_factor": rtf,
        "cpu_s": best_cpu,
        "realtime_factor_cpu": duration / best_cpu,
        "us_per_control_period": best / (duration * 2000.0) * 1e6,
        "substeps": exp.substeps,
        "batch_runs": batch,
        "batch_threads": threads,
        "batch_wall_s": wall,
        "batch_runs_per_s": batch as f64 / wall,
        "batch_realtime_factor": batch as f64 * duration / wall,
        "samples": n,
    });
    if json_out {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "realtime factor {rtf:.0}x on one core ({:.0}x by CPU time; {:.3} us per 0.5 ms period); \
             batch {:.1} runs/s on {threads} threads ({:.0}x real time)",
            duration / best_cpu,
            best / (duration * 2000.0) * 1e6,
            batch as f64 / wall,
            batch as f64 * duration / wall
        );
    }
    Ok(())
}

/// CPU time consumed by this thread (s): unlike wall time, not inflated when
/// other processes share the core.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn rms_diff(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n as f64).sqrt()
}

fn convergence(json_out: bool) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for (name, mut exp) in [("gantry", gantry(8.0)), ("inverted", inverted(8.0))] {
        // Quantisation would hide the integrator's error: study the ideal sensors
        // and DAC, the rest (friction, estimator, controller) as in full fidelity.
        exp.params.dac_bits = 0;
        exp.params.x_resolution_m = 0.0;
        exp.params.theta_counts_per_rev = 0;
        let mut finest = exp.clone();
        finest.substeps = 80;
        let fine = simulate(&finest).recording;
        for n in [1u32, 2, 4, 8] {
            let mut e = exp.clone();
            e.substeps = n;
            let t0 = Instant::now();
            let r = simulate(&e).recording;
            let wall = t0.elapsed().as_secs_f64();
            let mut e10 = exp.clone();
            e10.substeps = n * 10;
            let r10 = simulate(&e10).recording;
            rows.push(json!({
                "experiment": name,
                "substeps": n,
                "step_us": 500.0 / n as f64,
                "x_rms_vs_10x_m": rms_diff(&r.x, &r10.x),
                "theta_rms_vs_10x_rad": rms_diff(&r.theta, &r10.theta),
                "x_rms_vs_80_m": rms_diff(&r.x, &fine.x),
                "theta_rms_vs_80_rad": rms_diff(&r.theta, &fine.theta),
                "wall_s": wall,
            }));
        }
    }
    if json_out {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!("experiment substeps step_us  x_rms_vs_10x_m  theta_rms_vs_10x_rad");
        for r in &rows {
            println!(
                "{:10} {:8} {:7.1} {:15.3e} {:21.3e}",
                r["experiment"].as_str().unwrap_or(""),
                r["substeps"],
                r["step_us"].as_f64().unwrap_or(0.0),
                r["x_rms_vs_10x_m"].as_f64().unwrap_or(0.0),
                r["theta_rms_vs_10x_rad"].as_f64().unwrap_or(0.0)
            );
        }
    }
    Ok(())
}
