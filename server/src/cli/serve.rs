//! `cartpole-lab serve [--db FILE] [--bind 127.0.0.1:8080] [--rig-serial NAME=/dev/ttyX]...
//! [--sim-effect [RIG/]NAME:PARAM=VALUE,...]...`: the lab server. Creates the database
//! file if needed, marks the runs a previous process left unfinished as `interrupted`,
//! starts the rigs (by default one simulated rig, `sim-1`, its plant the declared model
//! plus any `--sim-effect`) and serves the API and the web UI.

use super::sim_effect::{per_rig, SimEffect};
use crate::http::state::AppState;
use crate::lab::accounts::passwords::PasswordPool;
use crate::lab::accounts::tokens::TokenPolicy;
use crate::lab::rigs::driver::{EmulatedRig, RigDriver};
use crate::lab::rigs::rt_rig::{self, RtRig};
use crate::lab::rigs::{RigSpec, Rigs};
use crate::lab::Config;
use anyhow::Context;
use rt_loop::effects::Effects;
use rt_loop::RigParams;
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// The SQLite database file (created if missing).
    #[arg(long, default_value = "cartpole-lab.db")]
    pub db: PathBuf,
    /// Address to listen on (port 0 picks a free port; the address is printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub bind: String,
    /// A real rig on a serial device, `NAME=/dev/ttyX` (repeatable).
    #[arg(long = "rig-serial", value_name = "NAME=DEVICE")]
    pub rig_serial: Vec<String>,
    #[command(flatten)]
    pub serial: rt_rig::SerialTiming,
    /// Parameters file (TOML or JSON) of the rigs' model; the paper's by default.
    #[arg(long, value_name = "FILE")]
    pub rig_params: Option<PathBuf>,
    /// Number of simulated rigs (`sim-1`, `sim-2`, ...).
    #[arg(long, default_value_t = 1)]
    pub sim_rigs: usize,
    /// Physics the simulated rigs have but their declared model (--rig-params, used
    /// by the precheck and the diagnosis) leaves out, to teach the mismatch
    /// diagnosis: `[RIG/]NAME:PARAM=VALUE[,PARAM=VALUE]` with the effect names and
    /// parameters of recording-format.md, e.g. `actuator_lag:tau_s=0.02` (every
    /// simulated rig) or `sim-2/force_gain_error:gain=0.8` (that rig only).
    /// Repeatable.
    #[arg(long = "sim-effect", value_name = "[RIG/]NAME:PARAM=VALUE,...")]
    pub sim_effect: Vec<SimEffect>,
    /// The web UI's built files.
    #[arg(long, default_value = "web/dist")]
    pub web_dir: PathBuf,
    /// Most jobs one student may have queued on one rig.
    #[arg(long, default_value_t = 5)]
    pub queue_limit: i64,
    /// The URL users reach the lab at, e.g. `https://lab.example.edu` behind a TLS
    /// reverse proxy: state-changing browser requests must come from its origin, and
    /// an https URL makes the session cookie `Secure`. Without it the Origin must
    /// match the request's Host.
    #[arg(long, value_name = "URL")]
    pub public_url: Option<String>,
    /// Take the client's address (for the login limits) from the last
    /// `X-Forwarded-For` hop: only behind a reverse proxy that sets it.
    #[arg(long)]
    pub forwarded_for: bool,
    /// Lifetime of a new API token that asks for none (days).
    #[arg(long, default_value_t = 90, value_parser = clap::value_parser!(i64).range(1..=3650))]
    pub token_days: i64,
    /// Longest lifetime an API token may ask for (days).
    #[arg(long, default_value_t = 365, value_parser = clap::value_parser!(i64).range(1..=3650))]
    pub token_max_days: i64,
}

/// How often expired sessions and tokens are deleted (and once at start).
const PURGE_EVERY: std::time::Duration = std::time::Duration::from_secs(3600);

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,sqlx=warn".into()),
        )
        .with_writer(std::io::stderr)
        .try_init();
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(serve(args))
}

/// A simulated rig: the rt-loop's 2 kHz loop on the simulated DAQ, or the emulated
/// rig if the loop cannot start here.
/// `effects` is the concealed physics of its plant (`--sim-effect`).
fn sim_driver(name: &str, params: &RigParams, effects: Effects) -> Box<dyn RigDriver> {
    match RtRig::simulated(params, effects, rt_rig::loop_config()) {
        Ok(r) => Box::new(r),
        Err(e) => {
            tracing::warn!(
                "rig {name}: the real-time loop did not start ({e}); using the emulated rig"
            );
            Box::new(EmulatedRig::default())
        }
    }
}

/// A serial rig: open the board, start the loop, home. `None` (offline) on failure.
fn serial_driver(
    name: &str,
    device: &str,
    timing: &rt_rig::SerialTiming,
    params: &RigParams,
) -> Option<Box<dyn RigDriver>> {
    let rig = timing
        .config(device)
        .and_then(|cfg| RtRig::serial(cfg, params, rt_rig::loop_config()));
    match rig {
        Ok(rig) => Some(Box::new(rig)),
        Err(e) => {
            tracing::error!("rig {name} on {device}: {e}; the rig is offline");
            None
        }
    }
}

fn rig_specs(args: &Args, params: &RigParams) -> anyhow::Result<Vec<RigSpec>> {
    let params_file = args.rig_params.as_ref().map(|p| p.display().to_string());
    let names: Vec<String> = (1..=args.sim_rigs).map(|i| format!("sim-{i}")).collect();
    let effects =
        per_rig(&args.sim_effect, &names).map_err(|e| anyhow::anyhow!("--sim-effect: {e}"))?;
    let mut specs = Vec::new();
    for (name, effects) in names.into_iter().zip(effects) {
        specs.push(RigSpec {
            driver: Some(sim_driver(&name, params, effects)),
            name,
            backend: "simulated",
            device: None,
            params_file: params_file.clone(),
            params: params.clone(),
            link: None,
        });
    }
    for s in &args.rig_serial {
        let (name, dev) = s
            .split_once('=')
            .with_context(|| format!("--rig-serial `{s}`: expected NAME=DEVICE"))?;
        crate::lab::accounts::users::validate_name("--rig-serial", name)
            .map_err(|e| anyhow::anyhow!("--rig-serial `{s}`: name {}", e.reason))?;
        if name == "virtual" || specs.iter().any(|r| r.name == name) {
            anyhow::bail!("--rig-serial `{s}`: the name `{name}` is taken");
        }
        specs.push(RigSpec {
            name: name.to_string(),
            backend: "serial",
            device: Some(dev.to_string()),
            params_file: params_file.clone(),
            params: params.clone(),
            driver: serial_driver(name, dev, &args.serial, params),
            link: None,
        });
    }
    Ok(specs)
}

async fn serve(args: Args) -> anyhow::Result<()> {
    let params = match &args.rig_params {
        Some(p) => RigParams::load(p).with_context(|| format!("--rig-params {}", p.display()))?,
        None => RigParams::default(),
    };
    let pool = crate::db::open(&args.db)
        .await
        .with_context(|| format!("opening the database {}", args.db.display()))?;
    let interrupted = crate::lab::jobs::store::interrupt_running(&pool).await?;
    if interrupted > 0 {
        tracing::warn!(
            "{interrupted} job(s) were running when the server stopped: marked interrupted"
        );
    }
    // Opening boards and homing block: off the async threads.
    let specs = {
        let (a, p) = (args.clone(), params.clone());
        tokio::task::spawn_blocking(move || rig_specs(&a, &p)).await??
    };
    let mut specs = specs;
    let local: Vec<String> = specs.iter().map(|s| s.name.clone()).collect();
    specs.extend(crate::lab::rigs::remote_specs(&pool, &local).await?);
    let rigs = Rigs::register(&pool, specs).await?;
    let public_origin = args
        .public_url
        .as_deref()
        .map(crate::http::csrf::origin_of)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--public-url: {e}"))?;
    if args.token_days > args.token_max_days {
        anyhow::bail!("--token-days must be at most --token-max-days");
    }
    let config = Config {
        queued_limit_rig: args.queue_limit,
        web_dir: args.web_dir.clone(),
        public_origin,
        forwarded_for: args.forwarded_for,
        tokens: TokenPolicy {
            default_days: args.token_days,
            max_days: args.token_max_days,
        },
        ..Config::default()
    };
    crate::lab::accounts::tokens::spawn_purger(pool.clone(), PURGE_EVERY);
    // The dummy hash unknown names are checked against, made before the first login.
    PasswordPool::global().prepare().await?;
    let state = AppState::new(pool, config, rigs);
    crate::lab::jobs::rig_worker::spawn_all(&state.lab);
    crate::lab::jobs::runner::resume_virtual(&state.lab).await?;
    crate::http::grading::resume_grading(&state).await?;
    crate::lab::lti::spawn_workers(&state.lti_service());
    // Recordings stored before the column codec are rewritten in the background:
    // readers take either codec meanwhile.
    let db = state.db.clone();
    tokio::spawn(async move {
        match crate::lab::jobs::store::migrate_recordings(&db, 64).await {
            Ok(0) => {}
            Ok(n) => tracing::info!("{n} recording(s) rewritten to the column codec"),
            Err(e) => tracing::error!("rewriting recordings to the column codec: {e}"),
        }
    });
    let listener = tokio::net::TcpListener::bind(&args.bind)
        .await
        .with_context(|| format!("binding {}", args.bind))?;
    let addr = listener.local_addr()?;
    println!("listening on http://{addr}");
    std::io::stdout().flush()?;
    let app = crate::http::router(state).into_make_service_with_connect_info::<SocketAddr>();
    axum::serve(listener, app)
        .with_graceful_shutdown(async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
    Ok(())
}
