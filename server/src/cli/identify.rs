//! `cartpole-lab identify`: a rig parameter file from the paper's identification
//! experiments: sinusoidal forces with the rod removed (seed fig. 5) give the cart's
//! mass and friction, the pendulum's free decay (fig. 6) its inertia and friction.
//! `--simulate DIR` writes the two experiments run on a virtual rig, to try it.

use anyhow::Context;
use diagnosis::identify;
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Recording of sinusoidal forces with the rod removed (open_loop, cart_only).
    #[arg(long, value_name = "CART.csv")]
    pub cart: Option<PathBuf>,
    /// Recording of the pendulum's free decay (free_decay, gantry).
    #[arg(long, value_name = "DECAY.csv")]
    pub decay: Option<PathBuf>,
    /// The rig file to start from (the paper's rig by default).
    #[arg(long, value_name = "RIG")]
    pub rig: Option<PathBuf>,
    /// Where to write the identified rig file (.toml or .json).
    #[arg(short, long, value_name = "OUT", default_value = "rig.toml")]
    pub output: PathBuf,
    /// Instead: write the two identification experiments, run on the rig of `--rig`,
    /// as DIR/cart_sines.csv and DIR/free_decay.csv (with their sidecars).
    #[arg(long, value_name = "DIR")]
    pub simulate: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let base = match &args.rig {
        Some(p) => RigParams::load(p).with_context(|| format!("--rig {}", p.display()))?,
        None => RigParams::default(),
    };
    if let Some(dir) = &args.simulate {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let (cart, decay) = identify::experiments(&base, 15.0, 0.5);
        cart.write(&dir.join("cart_sines.csv"))?;
        decay.write(&dir.join("free_decay.csv"))?;
        println!(
            "Wrote {} and {}.",
            dir.join("cart_sines.csv").display(),
            dir.join("free_decay.csv").display()
        );
        return Ok(());
    }
    if args.cart.is_none() && args.decay.is_none() {
        anyhow::bail!("give --cart CART.csv and/or --decay DECAY.csv (or --simulate DIR)");
    }
    let mut rig = base.clone();
    if let Some(p) = &args.cart {
        let rec = Recording::read(p).with_context(|| format!("reading {}", p.display()))?;
        let id = identify::cart(&rec, &rig).with_context(|| format!("--cart {}", p.display()))?;
        report("cart, sinusoidal forces (fig. 5)", &id, "mm");
        rig = id.params;
    }
    if let Some(p) = &args.decay {
        let rec = Recording::read(p).with_context(|| format!("reading {}", p.display()))?;
        let id =
            identify::pendulum(&rec, &rig).with_context(|| format!("--decay {}", p.display()))?;
        report("pendulum free decay (fig. 6)", &id, "mrad");
        rig = id.params;
    }
    rig.validate()?;
    rig.save(&args.output)?;
    println!("Rig parameters written to {}.", args.output.display());
    Ok(())
}

fn report(what: &str, id: &identify::Identified, unit: &str) {
    println!(
        "{what}: prediction RMS error {:.4} -> {:.4} {unit}",
        id.rms_before * 1e3,
        id.rms_after * 1e3
    );
    for e in &id.estimates {
        println!("  {:<36} {:>12.6} {}", e.name, e.value, e.unit);
    }
}
