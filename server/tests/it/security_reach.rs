//! An instructor sees and acts on a student's work only within the courses they
//! teach: enrolling a student opens neither their earlier runs nor their rig time.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;

#[tokio::test(flavor = "multi_thread")]
async fn enrolling_a_student_does_not_open_their_other_work() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, _) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let practice = job("virtual", "gantry", K_GANTRY, json!({"kind": "zero"}), 0.5);
    let (st, j) = alice.post("/api/jobs", practice.clone()).await;
    assert_eq!(st, StatusCode::CREATED, "{j}");
    let id = j["id"].as_i64().unwrap();
    // Another instructor enrols Alice in their own course.
    let dan = Api::bearer(&s, &add_user(&s.db, "instructor", "dan", "instructor-pw"));
    let (_, course) = dan.post("/api/courses", json!({"name": "Robotics"})).await;
    let (st, c) = dan
        .post(
            &format!("/api/courses/{}/members", course["id"]),
            json!({"user": "alice"}),
        )
        .await;
    assert_eq!(st, StatusCode::OK, "{c}");
    // Her work from before is still not his to read or cancel.
    assert_eq!(
        dan.get(&format!("/api/jobs/{id}")).await.0,
        StatusCode::NOT_FOUND
    );
    let (st, _) = dan.post(&format!("/api/jobs/{id}/cancel"), json!({})).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let (_, list) = dan.get("/api/jobs").await;
    assert!(
        !list.as_array().unwrap().iter().any(|j| j["id"] == id),
        "{list}"
    );
    // Her own instructor still sees it.
    assert_eq!(
        carol.get(&format!("/api/jobs/{id}")).await.0,
        StatusCode::OK
    );
    // Runs she makes in his course from now on are his to see.
    let (_, later) = alice.post("/api/jobs", practice).await;
    assert_eq!(
        dan.get(&format!("/api/jobs/{}", later["id"])).await.0,
        StatusCode::OK
    );
    // And he gives rig time only to students of his own courses.
    let (st, e) = dan
        .post(
            "/api/rigs/sim-1/slots",
            json!({"start": "2030-01-01T09:00:00Z", "end": "2030-01-01T10:00:00Z", "student": "bob"}),
        )
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "student", "{e}");
    let (st, e) = dan
        .post(
            "/api/rigs/sim-1/slots",
            json!({"start": "2030-01-01T09:00:00Z", "end": "2030-01-01T10:00:00Z", "student": "alice"}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{e}");
}
