//! The OpenAPI document the server serves is the one committed at
//! `web/src/api/openapi.json`, from which the web's TypeScript types and the Python
//! client are generated: a route or body change that is not regenerated fails here.
//! `UPDATE_OPENAPI=1 cargo test --release -p server --test it openapi_document`
//! rewrites the copy (then `npm run api:types` in `web/` regenerates the types).

use crate::common::*;
use serde_json::Value;
use std::path::PathBuf;

fn committed_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../web/src/api/openapi.json")
}

#[tokio::test(flavor = "multi_thread")]
async fn the_committed_document_is_the_served_one() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (status, served) = Api::anonymous(&s).get("/api/openapi.json").await;
    assert_eq!(status, reqwest::StatusCode::OK, "{served}");
    assert!(served["paths"].as_object().is_some_and(|p| !p.is_empty()));

    let path = committed_path();
    if std::env::var_os("UPDATE_OPENAPI").is_some() {
        let text = serde_json::to_string_pretty(&served).unwrap() + "\n";
        std::fs::write(&path, text).unwrap();
        return;
    }
    let text =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let committed: Value = serde_json::from_str(&text).unwrap();
    if committed != served {
        let changed: Vec<String> = changed_paths(&committed, &served);
        panic!(
            "web/src/api/openapi.json is not what the server serves (differs at {}); \
             regenerate it: UPDATE_OPENAPI=1 cargo test --release -p server --test it \
             openapi_document, then `npm run api:types` in web/",
            changed.join(", ")
        );
    }
}

/// The JSON pointers (at most 10) where two documents differ, for the failure message.
fn changed_paths(a: &Value, b: &Value) -> Vec<String> {
    fn walk(a: &Value, b: &Value, at: String, out: &mut Vec<String>) {
        if out.len() >= 10 || a == b {
            return;
        }
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let null = Value::Null;
                    let key = k.replace('~', "~0").replace('/', "~1");
                    walk(
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        format!("{at}/{key}"),
                        out,
                    );
                }
            }
            _ => out.push(if at.is_empty() { "/".into() } else { at }),
        }
    }
    let mut out = Vec::new();
    walk(a, b, String::new(), &mut out);
    out
}
