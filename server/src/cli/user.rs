//! `cartpole-lab user add --role instructor --name NAME --password-stdin [--db FILE]`:
//! create an account and print a bearer API token for it.

use crate::lab::accounts::credentials::issue_credential;
use crate::lab::accounts::Role;
use anyhow::Context;
use std::io::BufRead;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: UserCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum UserCommand {
    /// Create an account and print a bearer API token for it.
    Add(AddArgs),
}

#[derive(clap::Args, Debug)]
pub struct AddArgs {
    /// student, instructor or admin.
    #[arg(long)]
    pub role: Role,
    #[arg(long)]
    pub name: String,
    /// Read the password from the first line of standard input.
    #[arg(long, required = true)]
    pub password_stdin: bool,
    /// The SQLite database file (created if missing).
    #[arg(long, default_value = "cartpole-lab.db")]
    pub db: PathBuf,
}

impl clap::ValueEnum for Role {
    fn value_variants<'a>() -> &'a [Self] {
        &[Role::Student, Role::Instructor, Role::Admin]
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.as_str()))
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        UserCommand::Add(a) => add(a),
    }
}

fn add(a: AddArgs) -> anyhow::Result<()> {
    let mut line = String::new();
    std::io::stdin()
        .lock()
        .read_line(&mut line)
        .context("reading the password from stdin")?;
    let password = line.trim_end_matches(['\n', '\r']).to_string();
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(async {
            let pool = crate::db::open(&a.db)
                .await
                .with_context(|| format!("opening the database {}", a.db.display()))?;
            let id = crate::lab::accounts::users::create_user(&pool, &a.name, &password, a.role)
                .await
                .map_err(|e| {
                    anyhow::anyhow!(
                        "{}",
                        e.field.map(|f| format!("{f}: ")).unwrap_or_default() + &e.reason
                    )
                })?;
            let (_, token) = issue_credential(&pool, id, "token", Some("cli"))
                .await
                .map_err(|e| anyhow::anyhow!("{}", e.reason))?;
            println!("{token}");
            pool.close().await;
            Ok(())
        })
}
