//! A roster import is one transaction, all of it or nothing, and bounded in size.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;

#[tokio::test(flavor = "multi_thread")]
async fn a_roster_import_is_all_or_nothing_and_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, c1) = class(&s, &["alice"]).await;
    let (_, c2) = carol.post("/api/courses", json!({"name": "Second"})).await;
    let c2 = c2["id"].as_i64().unwrap();
    // Two imports racing: each has its own students and both share some new names.
    let roster = |own: &str| {
        let mut csv = String::from("name,password\n");
        for i in 0..12 {
            csv.push_str(&format!("{own}{i},password-{i}\n"));
        }
        for i in 0..12 {
            csv.push_str(&format!("shared{i},password-{i}\n"));
        }
        csv
    };
    let (ann, ben) = (roster("ann"), roster("ben"));
    let (p1, p2) = (
        format!("/api/courses/{c1}/roster"),
        format!("/api/courses/{c2}/roster"),
    );
    let (a, b) = tokio::join!(carol.post_csv(&p1, &ann), carol.post_csv(&p2, &ben));
    let (_, users) = carol.get("/api/users").await;
    let names: Vec<String> = users
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|u| u["name"].as_str().map(String::from))
        .collect();
    for ((st, body), own) in [(a, "ann"), (b, "ben")] {
        let created = (0..12)
            .filter(|i| names.contains(&format!("{own}{i}")))
            .count();
        if st == StatusCode::OK {
            assert_eq!(created, 12, "{body}");
        } else {
            assert_eq!(st, StatusCode::CONFLICT, "{body}");
            assert_eq!(created, 0, "a failed import left {created} of its students");
        }
    }
    // Over the stated size: refused before anything is hashed.
    let mut big = String::from("name,password\n");
    for i in 0..1001 {
        big.push_str(&format!("big{i},password-{i}\n"));
    }
    let (st, e) = carol
        .post_csv(&format!("/api/courses/{c1}/roster"), &big)
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "roster", "{e}");
}
