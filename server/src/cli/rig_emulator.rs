//! `cartpole-lab rig-emulator`: emulate the rig's interface board behind a
//! pseudo-terminal. Prints the pty's path on the first line of stdout; a host opens
//! it as it would open the board's `/dev/ttyACM0` and speaks rt-loop/PROTOCOL.md to
//! it. The plant behind the board is the virtual rig (the paper's parameters, or a
//! rig parameter file), with `--effect` the physics that rig's declared model leaves
//! out (a board whose plant the host's model gets wrong, for the diagnosis).

use anyhow::Context;
use rt_loop::daq::emulator::{BoardEmulator, EmulatorConfig};
use rt_loop::RigParams;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Rig parameter file (TOML or JSON); the paper's rig by default.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// What the cart counter reads at the track's centre (counts), as a board that
    /// powered up elsewhere would: the host must home.
    #[arg(long, default_value_t = 0)]
    pub x_counter_offset: i64,
    /// Physics the emulated plant has and the parameter file leaves out:
    /// `NAME:PARAM=VALUE[,PARAM=VALUE]`, names of recording-format.md's vocabulary,
    /// e.g. `actuator_delay:delay_s=0.006`. Repeatable.
    #[arg(long = "effect", value_name = "NAME:PARAM=VALUE,...")]
    pub effect: Vec<super::sim_effect::SimEffect>,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Print the board's counters every this many seconds on stderr (0: never).
    #[arg(long, default_value_t = 5.0)]
    pub status_every: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let params = match &args.params {
        Some(p) => RigParams::load(p).with_context(|| format!("reading {}", p.display()))?,
        None => RigParams::default(),
    };
    if let Some(e) = args.effect.iter().find(|e| e.rig.is_some()) {
        anyhow::bail!(
            "--effect {}: the emulator is one board; drop the `RIG/` prefix",
            e.effect.effect
        );
    }
    let effects = super::sim_effect::effects_for(&args.effect, "")
        .map_err(|e| anyhow::anyhow!("--effect: {e}"))?;
    let cfg = EmulatorConfig {
        params,
        effects,
        x_counter_offset: args.x_counter_offset,
        ..Default::default()
    };
    let emu = BoardEmulator::start(cfg).context("opening a pseudo-terminal")?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", emu.path().display())?;
    out.flush()?;
    drop(out);
    let t0 = Instant::now();
    let mut last_status = Instant::now();
    while emu.is_running() {
        if args
            .seconds
            .is_some_and(|s| t0.elapsed().as_secs_f64() >= s)
        {
            break;
        }
        if args.status_every > 0.0 && last_status.elapsed().as_secs_f64() >= args.status_every {
            last_status = Instant::now();
            let s = emu.status();
            eprintln!(
                "rig-emulator: frames {} bad {} out-of-order {} watchdog trips {} armed {} output {:.3} V steps {} x {:.4} m theta {:.4} rad",
                s.frames_ok, s.bad_frames, s.out_of_order, s.watchdog_trips, s.armed, s.output_v, s.steps, s.x_m, s.theta_rad
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    emu.stop();
    Ok(())
}
