//! The committed offline data of the sqlx query macros (`server/.sqlx/`) is current.
//! A build reads it instead of a database, so a schema change that alters a query's
//! shape would otherwise go unnoticed until run time. Each `query-HASH.json` holds a
//! query and what describing it gave (columns: names, types; their nullability; the
//! parameters); here every query is described again against a fresh database with
//! the embedded migrations and must give the same, its hash must be its text's, and
//! its text must still be in the server's source (else the file is an orphan). A
//! query added to the code without its file fails the build itself (offline mode).

use sha2::{Digest, Sha256};
use sqlx::Executor;
use std::path::{Path, PathBuf};

const FIX: &str = "run scripts/sqlx-prepare.sh and commit server/.sqlx";

/// Every `.rs` and `.sql` file under `dir`, concatenated.
fn source_text(dir: &Path, out: &mut String) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            source_text(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs" || x == "sql") {
            out.push_str(&std::fs::read_to_string(&p).unwrap());
        }
    }
}

/// The query's first line, to name it in a message.
fn head(sql: &str) -> String {
    let line = sql.lines().next().unwrap_or_default();
    line.chars().take(100).collect()
}

#[tokio::test]
async fn the_offline_query_data_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(".sqlx"))
        .expect("server/.sqlx holds the offline query data")
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("query-") && n.ends_with(".json"))
        })
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no offline query data: {FIX}");
    let mut source = String::new();
    source_text(&root.join("src"), &mut source);

    let dir = tempfile::tempdir().unwrap();
    let pool = server::db::open(&dir.path().join("describe.db"))
        .await
        .unwrap();
    let mut bad = Vec::new();
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let stored: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
        let sql = stored["query"].as_str().unwrap_or_default();
        let hash = hex::encode(Sha256::digest(sql.as_bytes()));
        if stored["hash"].as_str() != Some(&hash) || name != format!("query-{hash}.json") {
            bad.push(format!(
                "{name}: its hash is not its query's ({})",
                head(sql)
            ));
            continue;
        }
        // The text as written in a Rust string literal (quotes and backslashes escaped).
        let escaped = sql.replace('\\', "\\\\").replace('"', "\\\"");
        if !source.contains(sql) && !source.contains(&escaped) {
            bad.push(format!("{name}: no longer in the source ({})", head(sql)));
            continue;
        }
        match pool.describe(sql).await {
            Err(e) => bad.push(format!("{name}: {e} ({})", head(sql))),
            Ok(d) => {
                let now = serde_json::to_value(&d).unwrap();
                if now != stored["describe"] {
                    bad.push(format!(
                        "{name}: the schema gives another shape for `{}`\n  stored: {}\n  now:    {}",
                        head(sql),
                        stored["describe"],
                        now
                    ));
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{} of {} offline query files are not current ({FIX}):\n{}",
        bad.len(),
        files.len(),
        bad.join("\n")
    );
}
