//! Login limits per name and address and per address, an admin lifting a pause,
//! and an unknown name costing a password check like a known one.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;
use std::time::Instant;

/// A login from `addr` (the server trusts X-Forwarded-For here): its status.
async fn login_from(s: &Server, addr: &str, name: &str, pw: &str) -> StatusCode {
    reqwest::Client::new()
        .post(format!("{}/api/login", s.base))
        .header("x-forwarded-for", addr)
        .json(&json!({"name": name, "password": pw}))
        .send()
        .await
        .unwrap()
        .status()
}

#[tokio::test(flavor = "multi_thread")]
async fn login_limits_are_per_name_and_address_and_an_admin_lifts_them() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &["--forwarded-for"]);
    let admin = Api::bearer(&s, &add_user(&s.db, "admin", "root", "admin-password"));
    class(&s, &["alice"]).await;
    let mallory = "10.0.0.66";
    for _ in 0..5 {
        assert_eq!(
            login_from(&s, mallory, "alice", "guess").await,
            StatusCode::UNAUTHORIZED
        );
    }
    assert_eq!(
        login_from(&s, mallory, "alice", "guess").await,
        StatusCode::TOO_MANY_REQUESTS
    );
    // Alice, from her own address, is not locked out.
    assert_eq!(
        login_from(&s, "10.0.0.5", "alice", "alice-password").await,
        StatusCode::OK
    );
    // An admin lifts the pause.
    let (_, me) = Api::login(&s, "alice", "alice-password")
        .await
        .get("/api/me")
        .await;
    let (st, r) = admin
        .send(
            reqwest::Method::DELETE,
            &format!("/api/users/{}/login-pause", me["id"]),
            None,
        )
        .await;
    assert_eq!(st, StatusCode::OK, "{r}");
    assert_eq!(
        login_from(&s, mallory, "alice", "guess").await,
        StatusCode::UNAUTHORIZED
    );
    // Spraying names from one address: 30 wrong logins (plus what the bucket drained
    // meanwhile, one per 10 s), then a pause.
    let sprayer = "10.0.0.77";
    let t0 = Instant::now();
    let mut wrong = 0;
    while login_from(&s, sprayer, &format!("user{wrong}"), "guess").await
        == StatusCode::UNAUTHORIZED
    {
        wrong += 1;
        let allowed = 30 + (t0.elapsed().as_secs_f64() / 10.0).ceil() as usize;
        assert!(wrong <= allowed, "{wrong} wrong logins and no pause");
    }
    assert!(wrong >= 30, "paused after {wrong}");
    assert_eq!(
        login_from(&s, sprayer, "user99", "guess").await,
        StatusCode::TOO_MANY_REQUESTS
    );
    assert_eq!(
        login_from(&s, "10.0.0.78", "user99", "guess").await,
        StatusCode::UNAUTHORIZED
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn an_unknown_name_costs_a_password_check() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &["--forwarded-for"]);
    class(&s, &["alice"]).await;
    // Interleaved, so that the machine's load weighs on both alike; medians.
    let (mut known, mut unknown) = (Vec::new(), Vec::new());
    for i in 0..9 {
        for (name, out) in [("alice", &mut known), ("nobody", &mut unknown)] {
            let t0 = Instant::now();
            let st = login_from(&s, &format!("10.1.0.{i}"), name, "wrong-password").await;
            out.push(t0.elapsed().as_secs_f64());
            assert_eq!(st, StatusCode::UNAUTHORIZED);
        }
    }
    known.sort_by(f64::total_cmp);
    unknown.sort_by(f64::total_cmp);
    let (k, u) = (known[4], unknown[4]);
    // An argon2 check is ~10x a database miss: a name oracle would show 10x.
    assert!(u > k / 3.0, "unknown {u:.4} s vs known {k:.4} s");
}
