//! The `cartpole-lab` command line: one module per subcommand.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

pub mod bench;
pub mod bench_agents;
pub mod bench_scale;
pub mod design;
pub mod diagnose;
pub mod grade;
pub mod identify;
pub mod lti;
pub mod rig;
pub mod rig_agent;
pub mod rig_emulator;
pub mod rt_bench;
pub mod serve;
pub mod sim_effect;
pub mod simulate;
pub mod user;

#[derive(Parser, Debug)]
#[command(
    name = "cartpole-lab",
    version,
    about = "A remote laboratory for control engineering around the cart-pendulum rig"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Start the lab: HTTP + WebSocket server, SQLite storage, rigs, web UI.
    Serve(serve::Args),
    /// Manage accounts.
    User(user::Args),
    /// Simulate an experiment on the virtual rig and write a recording.
    Simulate(simulate::Args),
    /// Benchmarks of the simulator.
    Bench(bench::Args),
    /// Design a controller: pole placement or LQR.
    Design(design::Args),
    /// Benchmark the 2 kHz real-time loop on the simulated rig.
    RtBench(rt_bench::Args),
    /// Emulate the rig's interface board behind a pseudo-terminal.
    RigEmulator(rig_emulator::Args),
    /// Grade a recording (or a folder of submissions) against an assignment.
    Grade(grade::Args),
    /// Diagnose the mismatch between a recording and the declared model.
    Diagnose(diagnose::Args),
    /// Identify a rig's parameters from identification experiments.
    Identify(identify::Args),
    /// Rigs served by rig agents: `rig add --name NAME` prints a rig token.
    Rig(rig::Args),
    /// Serve a rig on this machine to a lab server elsewhere (dials out over WebSocket).
    RigAgent(rig_agent::Args),
    /// LTI 1.3: register an LMS, list them, rotate the tool's key.
    Lti(lti::Args),
}

/// Parse the command line and run it; errors are printed, never panicked.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Serve(a) => serve::run(a),
        Command::User(a) => user::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Design(a) => design::run(a),
        Command::RtBench(a) => rt_bench::run(a),
        Command::RigEmulator(a) => rig_emulator::run(a),
        Command::Grade(a) => grade::run(a),
        Command::Diagnose(a) => diagnose::run(a),
        Command::Identify(a) => identify::run(a),
        Command::Rig(a) => rig::run(a),
        Command::RigAgent(a) => rig_agent::run(a),
        Command::Lti(a) => lti::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
