//! API tokens expire, are listed with their last use, revoked by their owner or
//! an admin, ended by a bearer logout, and deleted once expired.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread")]
async fn tokens_expire_are_listed_and_revoked() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Server::start(dir.path(), &["--token-days", "7", "--token-max-days", "30"]);
    let admin = Api::bearer(&s, &add_user(&s.db, "admin", "root", "admin-password"));
    class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let bob = Api::login(&s, "bob", "bob-password").await;
    let (st, e) = alice
        .post("/api/tokens", json!({"label": "x", "expires_in_days": 31}))
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "expires_in_days");
    let (st, t) = alice
        .post(
            "/api/tokens",
            json!({"label": "laptop", "expires_in_days": 7}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{t}");
    let id = t["id"].as_i64().unwrap();
    assert!(t["expires_at"].is_string(), "{t}");
    let tok = Api::bearer(&s, t["token"].as_str().unwrap());
    assert_eq!(tok.get("/api/me").await.0, StatusCode::OK);
    let (_, list) = alice.get("/api/tokens").await;
    let mine = &list.as_array().unwrap()[0];
    assert_eq!(mine["id"], id);
    assert!(mine["last_used_at"].is_string(), "{mine}");
    assert!(mine.get("token").is_none(), "{mine}");
    // Bob cannot revoke it, Alice can; then it stops working.
    let (st, _) = bob
        .send(reqwest::Method::DELETE, &format!("/api/tokens/{id}"), None)
        .await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let (st, _) = alice
        .send(reqwest::Method::DELETE, &format!("/api/tokens/{id}"), None)
        .await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    assert_eq!(tok.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    // An admin revokes anyone's.
    let (_, t) = bob.post("/api/tokens", json!({})).await;
    let bob_tok = Api::bearer(&s, t["token"].as_str().unwrap());
    let (st, _) = admin
        .send(
            reqwest::Method::DELETE,
            &format!("/api/tokens/{}", t["id"]),
            None,
        )
        .await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    assert_eq!(bob_tok.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    // Logging out with a bearer token ends that token.
    let (_, t) = bob.post("/api/tokens", json!({})).await;
    let bob_tok = Api::bearer(&s, t["token"].as_str().unwrap());
    let (st, _) = bob_tok.post("/api/logout", json!({})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    assert_eq!(bob_tok.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    // Expired credentials stop working and are deleted (at start and hourly).
    let (_, t) = bob.post("/api/tokens", json!({})).await;
    let old = Api::bearer(&s, t["token"].as_str().unwrap());
    let db = sqlx::SqlitePool::connect(&format!("sqlite://{}", s.db.display()))
        .await
        .unwrap();
    sqlx::query("UPDATE credentials SET expires_at = '2000-01-01T00:00:00.000Z' WHERE id = ?")
        .bind(t["id"].as_i64().unwrap())
        .execute(&db)
        .await
        .unwrap();
    assert_eq!(old.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    s.kill();
    let _s = Server::start(dir.path(), &[]);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let n: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM credentials WHERE expires_at < '2001'")
                .fetch_one(&db)
                .await
                .unwrap();
        if n == 0 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the expired token is still stored"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
