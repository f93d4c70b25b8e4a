//! `cartpole-lab rig-agent --server URL --token TOKEN --rig NAME (--serial DEVICE |
//! --sim) [--rig-params FILE]`: serve this machine's rig to a lab server elsewhere.
//! The agent dials out (wss through a proxy, ws in a test), so the lab room's
//! firewall needs no open port; it runs the 2 kHz loop and the supervisor here and
//! keeps every recording on disk until the server acknowledges it
//! (docs/agent-protocol.md, docs/deploy.md).

use crate::agent::{store::Store, Agent, Config};
use crate::lab::rigs::agent_protocol::Capabilities;
use crate::lab::rigs::rt_rig::{self, RtRig};
use anyhow::Context;
use rt_loop::effects::Effects;
use rt_loop::rt::LoopConfig;
use rt_loop::{Configuration, RigParams};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("backend").required(true).args(["serial", "sim"])))]
pub struct Args {
    /// The lab server's base URL: `wss://lab.example.edu` (or `ws://HOST:PORT`).
    #[arg(long)]
    pub server: String,
    /// The rig token `cartpole-lab rig add --name NAME` printed.
    #[arg(long)]
    pub token: String,
    /// The rig's name (the token's).
    #[arg(long)]
    pub rig: String,
    /// The interface board's serial device (`/dev/ttyACM0`, or a `rig-emulator` pty).
    #[arg(long, value_name = "DEVICE")]
    pub serial: Option<String>,
    /// A simulated rig (the loop on the simulated DAQ) instead of a board.
    #[arg(long)]
    pub sim: bool,
    /// The rig's model (TOML or JSON), declared to the server; the paper's by default.
    #[arg(long, value_name = "FILE")]
    pub rig_params: Option<PathBuf>,
    #[command(flatten)]
    pub serial_timing: rt_rig::SerialTiming,
    /// Where recordings wait for the server's acknowledgement.
    #[arg(long, value_name = "DIR", default_value = "cartpole-agent")]
    pub state_dir: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .try_init();
    crate::lab::accounts::users::validate_name("--rig", &args.rig)
        .map_err(|e| anyhow::anyhow!("--rig: {}", e.reason))?;
    let params = match &args.rig_params {
        Some(p) => RigParams::load(p).with_context(|| format!("--rig-params {}", p.display()))?,
        None => RigParams::default(),
    };
    let store = Store::open(&args.state_dir).context("--state-dir")?;
    // A process of its own: the loop may lock its memory (unlike in the server).
    let loop_cfg = LoopConfig {
        lock_memory: true,
        ..rt_rig::loop_config()
    };
    let (rig, backend) = match &args.serial {
        Some(dev) => (
            args.serial_timing
                .config(dev)
                .and_then(|cfg| RtRig::serial(cfg, &params, loop_cfg))
                .map_err(|e| anyhow::anyhow!("--serial {dev}: {e}"))?,
            "serial",
        ),
        None => (
            RtRig::simulated(&params, Effects::default(), loop_cfg)
                .map_err(|e| anyhow::anyhow!("--sim: {e}"))?,
            "simulated",
        ),
    };
    let capabilities = Capabilities {
        backend: backend.into(),
        device: args.serial.clone(),
        configurations: vec![
            Configuration::Gantry,
            Configuration::Inverted,
            Configuration::SwingUp,
            Configuration::CartOnly,
        ],
        control_rate_hz: params.sample_rate_hz,
        agent_version: env!("CARGO_PKG_VERSION").into(),
    };
    let cfg = Config {
        server: args.server,
        token: args.token,
        rig: args.rig,
        params,
        capabilities,
    };
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(async move { Agent::new(cfg, rig, store)?.run().await })
}
