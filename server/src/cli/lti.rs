//! `cartpole-lab lti ...`: register an LMS (LTI 1.3 platform), list the registered
//! ones, rotate the tool's signing key (docs/lti.md).

use crate::lab::error::ApiError;
use crate::lab::lti::{keys, platforms};
use anyhow::Context;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: LtiCommand,
    /// The SQLite database file (created if missing).
    #[arg(long, global = true, default_value = "cartpole-lab.db")]
    pub db: PathBuf,
}

#[derive(clap::Subcommand, Debug)]
pub enum LtiCommand {
    /// Register an LMS, or add deployments to one registered before.
    AddPlatform(AddPlatform),
    /// List the registered LMSs as JSON.
    ListPlatforms,
    /// Add a new signing key and retire the current one (published 7 more days).
    RotateKey,
}

#[derive(clap::Args, Debug)]
pub struct AddPlatform {
    /// The LMS's issuer (the `iss` of its id_tokens).
    #[arg(long)]
    pub issuer: String,
    /// The client id the LMS gave the lab.
    #[arg(long)]
    pub client_id: String,
    /// A deployment id of the lab in the LMS (repeat for more).
    #[arg(long = "deployment-id", required = true)]
    pub deployment_ids: Vec<String>,
    /// The LMS's OIDC authorisation ("authentication request") URL.
    #[arg(long)]
    pub auth_url: String,
    /// The LMS's OAuth 2 access-token URL.
    #[arg(long)]
    pub token_url: String,
    /// The LMS's public key-set (JWKS) URL.
    #[arg(long)]
    pub jwks_url: String,
}

fn err(e: ApiError) -> anyhow::Error {
    anyhow::anyhow!(
        "{}{}",
        e.field.map(|f| format!("{f}: ")).unwrap_or_default(),
        e.reason
    )
}

pub fn run(args: Args) -> anyhow::Result<()> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(async {
            let pool = crate::db::open(&args.db)
                .await
                .with_context(|| format!("opening the database {}", args.db.display()))?;
            match args.command {
                LtiCommand::AddPlatform(a) => {
                    let p = platforms::add(
                        &pool,
                        &platforms::NewPlatform {
                            issuer: a.issuer,
                            client_id: a.client_id,
                            deployment_ids: a.deployment_ids,
                            auth_url: a.auth_url,
                            token_url: a.token_url,
                            jwks_url: a.jwks_url,
                        },
                    )
                    .await
                    .map_err(err)?;
                    // The tool's key exists from now on: the LMS may fetch /lti/jwks.
                    keys::jwks(&pool).await.map_err(err)?;
                    println!("{}", serde_json::to_string_pretty(&p)?);
                    eprintln!(
                        "registered; give the LMS the lab's URLs: /lti/login (login initiation), \
                         /lti/launch (redirect and target link), /lti/jwks (key set); \
                         the lab's /lti/config page shows them in full"
                    );
                }
                LtiCommand::ListPlatforms => {
                    let ps = platforms::list(&pool).await.map_err(err)?;
                    println!("{}", serde_json::to_string_pretty(&ps)?);
                }
                LtiCommand::RotateKey => {
                    let kid = keys::rotate(&pool).await.map_err(err)?;
                    println!("{kid}");
                }
            }
            pool.close().await;
            Ok(())
        })
}
