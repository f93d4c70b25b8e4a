//! `cartpole-lab rig add --name NAME [--db FILE]`: a rig served by a rig agent on
//! another machine. Prints the rig token the agent connects with (shown once; only
//! its hash is stored). The running server takes the rig when its agent first
//! connects.

use anyhow::Context;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: RigCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum RigCommand {
    /// Add a rig served by a rig agent (or a new token for one) and print its token.
    Add(AddArgs),
}

#[derive(clap::Args, Debug)]
pub struct AddArgs {
    /// The rig's name (A-Z, a-z, 0-9, `.`, `_`, `-`; at most 64).
    #[arg(long)]
    pub name: String,
    /// The SQLite database file (created if missing).
    #[arg(long, default_value = "cartpole-lab.db")]
    pub db: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        RigCommand::Add(a) => add(a),
    }
}

fn add(a: AddArgs) -> anyhow::Result<()> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(async {
            let pool = crate::db::open(&a.db)
                .await
                .with_context(|| format!("opening the database {}", a.db.display()))?;
            let attached = crate::lab::rigs::store::attached(&pool, &a.name).await?;
            if attached.as_deref() == Some("local") {
                eprintln!(
                    "warning: rig `{}` was last attached to the server itself; a server that attaches it again ignores this token",
                    a.name
                );
            }
            let (_, token) = crate::lab::rigs::tokens::issue(&pool, &a.name)
                .await
                .map_err(|e| {
                    anyhow::anyhow!(
                        "{}",
                        e.field.map(|f| format!("--{f}: ")).unwrap_or_default() + &e.reason
                    )
                })?;
            println!("{token}");
            pool.close().await;
            Ok(())
        })
}
