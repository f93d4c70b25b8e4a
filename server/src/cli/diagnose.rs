//! `cartpole-lab diagnose REC.csv [--json] [--plot OUT.svg]`: the mismatch between a
//! recording and its declared model (REC.json beside REC.csv), located, named, fitted
//! and checked on held-out data. `--generated N` instead runs the diagnosis over N
//! generated recordings per experiment type and prints its scores and timing (the
//! benchmark; only in a build with the `generator` feature:
//! `cargo run --release -p server --features generator -- diagnose --generated 5`).

use anyhow::Context;
#[cfg(feature = "generator")]
use diagnosis::generator::{self, Kind};
use diagnosis::{diagnose, plot, Options};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The recording: REC.csv or REC.csv.gz (its sidecar REC.json is read from
    /// beside it), at 50 Hz to 10 kHz.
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
    /// With `--generated`: score the truth with its nuisance (parameters within
    /// tolerance, a finer integrator, sensor noise, sampling jitter, another
    /// velocity estimate), without it (the replay model itself), or both.
    #[arg(long, value_enum, default_value_t = NuisanceMode::Both)]
    pub nuisance: NuisanceMode,
    /// With `--generated`: only these parts of the nuisance (comma-separated; all
    /// by default), to see which of them hides an effect.
    #[arg(long, value_enum, value_delimiter = ',', value_name = "PART")]
    pub nuisance_parts: Vec<NuisancePart>,
    /// With multiple shooting, fit and compare on the ladder's refined horizons
    /// (start states and declared parameters fitted as nuisance): the default,
    /// accepted for scripts written when it was not.
    #[arg(long, conflicts_with = "raw_shooting")]
    pub refined_horizons: bool,
    /// With multiple shooting, fit and compare on the raw 0.25 s predictions from
    /// the measured states instead of the refined horizons (faster, and blind to
    /// effects near the detection limit).
    #[arg(long)]
    pub raw_shooting: bool,
    /// With `--generated`: only these experiment types (repeatable; all by default).
    #[arg(long = "experiment", value_name = "TYPE", value_parser = experiment_types())]
    pub experiments: Vec<String>,
}

/// The generator's experiment types, named as it names them.
#[cfg(feature = "generator")]
fn experiment_types() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(Kind::ALL.map(Kind::name))
}

/// Without the generator there are no types to list; `--generated` says why.
#[cfg(not(feature = "generator"))]
fn experiment_types() -> clap::builder::NonEmptyStringValueParser {
    clap::builder::NonEmptyStringValueParser::new()
}

/// Which generated truths the benchmark scores.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum NuisanceMode {
    Both,
    With,
    Without,
}

/// A part of the generator's nuisance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum NuisancePart {
    /// Parameters within their tolerances.
    Parameters,
    /// The finer integrator.
    Integrator,
    /// Sensor noise before the encoders' rounding.
    Noise,
    /// Sampling jitter.
    Jitter,
    /// The velocity estimate's other discretisation.
    Velocity,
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
        refined_horizons: !args.raw_shooting,
        ..Options::default()
    };
    if let Some(n) = args.generated {
        return benchmark(
            n,
            &opts,
            args.nuisance,
            &args.nuisance_parts,
            &args.experiments,
        );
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
        // What the recording showed the declared model to get wrong about itself
        // (another axis's encoder, force or travel), and what was used instead.
        for a in &out.report.input {
            println!("Input: {a}.");
        }
        println!(
            "Replay: {}; noise floor of the held-out errors {}; {} replays in {elapsed:.2} s.",
            out.replay,
            out.fit_floor
                .iter()
                .map(|(s, f)| format!("{} {f:.3e} {}", s.name(), s.unit()))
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
fn benchmark(
    _n: u64,
    _opts: &Options,
    _nuisance: NuisanceMode,
    _parts: &[NuisancePart],
    _experiments: &[String],
) -> anyhow::Result<()> {
    anyhow::bail!(
        "--generated: this build has no recording generator; build with \
         `cargo build --release -p server --features generator`"
    )
}

/// The generator's name for a part of its nuisance.
#[cfg(feature = "generator")]
fn part_of(part: generator::Part) -> NuisancePart {
    use generator::Part;
    match part {
        Part::Parameters => NuisancePart::Parameters,
        Part::Integrator => NuisancePart::Integrator,
        Part::Noise => NuisancePart::Noise,
        Part::Jitter => NuisancePart::Jitter,
        Part::Velocity => NuisancePart::Velocity,
    }
}

/// Score the diagnosis over generated recordings: `n` seeds per experiment type
/// and per case type (no effect, one, two, physics outside the vocabulary), on the
/// replay model itself and with the truth's nuisance; prints a line per case, a
/// summary per mode and the four criteria.
#[cfg(feature = "generator")]
fn benchmark(
    n: u64,
    opts: &Options,
    nuisance: NuisanceMode,
    parts: &[NuisancePart],
    experiments: &[String],
) -> anyhow::Result<()> {
    let kinds: Vec<Kind> = Kind::ALL
        .into_iter()
        .filter(|k| experiments.is_empty() || experiments.iter().any(|e| e == k.name()))
        .collect();
    use generator::{Nuisance, Spec, Summary};
    let typical = Nuisance::TYPICAL.only(|part| parts.is_empty() || parts.contains(&part_of(part)));
    let modes: &[bool] = match nuisance {
        NuisanceMode::Both => &[false, true],
        NuisanceMode::With => &[true],
        NuisanceMode::Without => &[false],
    };
    let mut summaries: Vec<(bool, Summary)> = Vec::new();
    for &with in modes {
        match (with, parts.is_empty()) {
            (false, _) => println!("== without nuisance"),
            (true, true) => println!("== with nuisance"),
            (true, false) => println!("== with nuisance: {parts:?} only"),
        }
        let nuisance = if with { typical } else { Nuisance::NONE };
        let mut scores = Vec::new();
        for &kind in &kinds {
            let mut specs: Vec<Spec> = (0..=2)
                .map(|effects| Spec {
                    effects,
                    extra: false,
                    nuisance,
                })
                .collect();
            if kind.shows_extra() {
                specs.push(Spec {
                    effects: 0,
                    extra: true,
                    nuisance,
                });
            }
            for spec in specs {
                for seed in 0..n {
                    let case = generator::generate_with(1000 + seed, kind, spec);
                    let t = Instant::now();
                    let out = diagnose(&case.recording, &RigParams::default(), opts, &|_, _| {})?;
                    let mut s = generator::score(&case, &out, t.elapsed().as_secs_f64());
                    s.shown = generator::shown(&case, opts);
                    let truth = if case.extras.is_empty() {
                        format!("{:?}", s.truth)
                    } else {
                        format!(
                            "[{}] (outside the vocabulary)",
                            case.extras
                                .iter()
                                .map(|e| e.name())
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    };
                    let shown = match s.shown {
                        Some(true) => " (shown)",
                        Some(false) => " (not shown)",
                        None => "",
                    };
                    println!(
                        "{:<12} seed {:>4} truth {truth} -> {} {:?} right {} params {:?} improvement {:.2} {:.2} s{shown}",
                        kind.name(),
                        s.seed,
                        s.verdict,
                        s.found,
                        s.right(),
                        s.param_error.iter().map(|e| format!("{e:.2}")).collect::<Vec<_>>(),
                        s.improvement,
                        s.seconds
                    );
                    scores.push(s);
                }
            }
        }
        for &kind in &kinds {
            let of: Vec<_> = scores.iter().filter(|s| s.kind == kind).cloned().collect();
            let right = of.iter().filter(|s| s.right()).count();
            println!("{:<12} {right}/{} right", kind.name(), of.len());
        }
        let sum = generator::summarise(&scores);
        println!("{sum:#?}");
        summaries.push((with, sum));
    }
    println!(
        "criterion                              floor  {}",
        summaries
            .iter()
            .map(|(w, _)| if *w { "with nuisance" } else { "without" })
            .collect::<Vec<_>>()
            .join("  ")
    );
    type Criterion = (&'static str, f64, fn(&Summary) -> f64);
    let rows: [Criterion; 4] = [
        ("single effect named first", 0.90, |s| s.top1_single),
        ("both effects of a pair found", 0.70, |s| s.both_found),
        ("clean run: no_significant_mismatch", 0.95, |s| {
            s.clean_correct
        }),
        ("outside the vocabulary: unexplained", 0.80, |s| {
            s.extra_unexplained
        }),
    ];
    for (name, floor, get) in rows {
        let cells: Vec<String> = summaries
            .iter()
            .map(|(_, s)| {
                let v = get(s);
                format!(
                    "{:>5.1} % {}",
                    100.0 * v,
                    if v >= floor { "ok  " } else { "FAIL" }
                )
            })
            .collect();
        println!("{name:<38} {:>3.0} %  {}", 100.0 * floor, cells.join("   "));
    }
    // Not criteria: the same scores over the cases whose held-out data show their
    // effects by the search's margin (`generator::shown`), the rest being beyond
    // any search that must find such a step.
    type Shown = (&'static str, fn(&Summary) -> (f64, usize));
    let shown: [Shown; 2] = [
        ("  of the singles the data show", |s| {
            (s.top1_single_shown, s.singles_shown)
        }),
        ("  of the pairs the data show", |s| {
            (s.both_found_shown, s.pairs_shown)
        }),
    ];
    for (name, get) in shown {
        let cells: Vec<String> = summaries
            .iter()
            .map(|(_, s)| {
                let (v, k) = get(s);
                format!("{:>5.1} % of {k:<3}", 100.0 * v)
            })
            .collect();
        println!("{name:<38}        {}", cells.join("   "));
    }
    Ok(())
}
