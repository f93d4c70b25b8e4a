//! `cartpole-lab diagnose REC.csv [--json] [--plot OUT.svg]`: the mismatch between a
//! recording and its declared model (REC.json beside REC.csv), located, named, fitted
//! and checked on held-out data. `--generated N` instead runs the diagnosis over N
//! generated recordings per experiment type and prints its scores and timing (the
//! benchmark; only in a build with the `generator` feature:
//! `cargo run --release -p server --features generator -- diagnose --generated 5`).

#[cfg(feature = "generator")]
use crate::diagnosis::generator::{self, Kind};
use crate::diagnosis::{diagnose, plot, Options};
use anyhow::Context;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The recording: REC.csv (its sidecar REC.json is read from beside it).
    #[arg(required_unless_present = "generated")]
    pub recording: Option<PathBuf>,
    /// Print the mismatch report as JSON (recording-format.md) instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Draw the before/after figure to this SVG file.
    #[arg(long, value_name = "OUT.svg")]
    pub plot: Option<PathBuf>,
    /// Rig parameter file (TOML or JSON) the sidecar's overrides apply to; the
    /// paper's rig by default.
    #[arg(long, value_name = "RIG")]
    pub rig: Option<PathBuf>,
    /// Fraction of the recording (from its start) the fits use; the rest is held out.
    #[arg(long, default_value_t = 0.6)]
    pub train_fraction: f64,
    /// Most effects to add.
    #[arg(long, default_value_t = 3)]
    pub max_effects: usize,
    /// Benchmark: diagnose N generated recordings per experiment type and effect
    /// count (0, 1, 2) and print the scores (needs a build with `--features
    /// generator`).
    #[arg(long, value_name = "N")]
    pub generated: Option<u64>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(0.2..=0.9).contains(&args.train_fraction) {
        anyhow::bail!(
            "--train-fraction must be within 0.2..0.9, got {}",
            args.train_fraction
        );
    }
    let base = match &args.rig {
        Some(p) => RigParams::load(p).with_context(|| format!("--rig {}", p.display()))?,
        None => RigParams::default(),
    };
    let opts = Options {
        train_fraction: args.train_fraction,
        max_effects: args.max_effects.max(1),
        ..Options::default()
    };
    if let Some(n) = args.generated {
        return benchmark(n, &opts);
    }
    let path = args
        .recording
        .as_ref()
        .context("a recording REC.csv is required")?;
    let rec = Recording::read(path).with_context(|| format!("reading {}", path.display()))?;
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} diagnosing [{bar:30}] {pos}/{len} candidate fits {elapsed}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let out = diagnose(&rec, &base, &opts, &progress)?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out.report)?);
    } else {
        print!("{}", out.report.summary());
        println!(
            "Replay: {}; noise floor {}; {} replays in {elapsed:.2} s.",
            out.method.describe(1.0 / rec.meta.sample_rate_hz),
            out.floors
                .iter()
                .map(|(s, f)| format!("{} {:.3e} {}", s.name(), f.total(), s.unit()))
                .collect::<Vec<_>>()
                .join(", "),
            out.evaluations
        );
    }
    if let Some(p) = &args.plot {
        let title = path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let svg = plot::svg(&out.traces, &out.report, &title)?;
        std::fs::write(p, svg).with_context(|| format!("writing {}", p.display()))?;
        if !args.json {
            println!("Figure written to {}.", p.display());
        }
    }
    Ok(())
}

/// The benchmark's generator is test code, left out of a default build.
#[cfg(not(feature = "generator"))]
fn benchmark(_n: u64, _opts: &Options) -> anyhow::Result<()> {
    anyhow::bail!(
        "--generated: this build has no recording generator; build with \
         `cargo build --release -p server --features generator`"
    )
}

/// Score the diagnosis over generated recordings: `n` seeds per experiment type
/// and per number of concealed effects.
#[cfg(feature = "generator")]
fn benchmark(n: u64, opts: &Options) -> anyhow::Result<()> {
    let mut scores = Vec::new();
    for kind in Kind::ALL {
        for effects in 0..=2 {
            for seed in 0..n {
                let case = generator::generate(1000 + seed, kind, effects);
                let t = Instant::now();
                let out = diagnose(&case.recording, &RigParams::default(), opts, &|_, _| {})?;
                let s = generator::score(&case, &out, t.elapsed().as_secs_f64());
                println!(
                    "{:<10} seed {:>4} truth {:?} found {:?} top1 {} params {:?} improvement {:.2} {:.2} s",
                    kind.name(),
                    s.seed,
                    s.truth,
                    s.found,
                    s.top1,
                    s.param_error.iter().map(|e| format!("{e:.2}")).collect::<Vec<_>>(),
                    s.improvement,
                    s.seconds
                );
                scores.push(s);
            }
        }
    }
    println!("{:#?}", generator::summarise(&scores));
    Ok(())
}
