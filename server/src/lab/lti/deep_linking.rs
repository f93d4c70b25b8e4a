//! Deep linking (LTI Deep Linking 2.0): an instructor launched from the LMS's
//! "add an activity" picks one of the course's lab assignments, or the rig
//! timetable; the lab answers the platform with an `LtiDeepLinkingResponse` JWT
//! signed by the tool's key, holding one `ltiResourceLink` content item (with a
//! line item for an assignment, so the LMS makes its gradebook column) posted to
//! the request's `deep_link_return_url`. The request is kept server-side under a
//! single-use ticket, which the picker's form carries (and which stands for a
//! CSRF token: the form works without cookies, inside the LMS's iframe).

use super::html::{autopost, esc, page};
use super::launch::Verified;
use super::{keys, random_token, refused, store, unix_now};
use crate::db;
use crate::lab::accounts::credentials::sha256_hex;
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::grading::store as gdb;
use serde_json::{json, Value};
use sqlx::SqlitePool;

/// How long the instructor may take to pick.
pub const TICKET_LIFE: time::Duration = time::Duration::minutes(30);

/// Keep the request; the ticket for the picker.
pub async fn begin(
    db: &SqlitePool,
    v: &Verified,
    course_id: i64,
    lab_url: &str,
) -> ApiResult<String> {
    let dl = v
        .token
        .deep_linking
        .as_ref()
        .ok_or_else(|| refused("deep_linking_settings", "missing"))?;
    let ticket = random_token();
    let data = dl
        .data
        .as_ref()
        .map(Value::to_string)
        .filter(|d| d.len() <= 4096);
    store::forget_expired_deep_links(db).await?;
    let kept = store::DeepLink {
        platform_id: v.platform.id,
        deployment_id: v.deployment_id.clone(),
        course_id,
        return_url: dl.deep_link_return_url.clone(),
        data,
        lab_url: lab_url.to_string(),
        expires_at: db::fmt_time(time::OffsetDateTime::now_utc() + TICKET_LIFE),
    };
    store::insert_deep_link(db, &sha256_hex(&ticket), &kept).await?;
    Ok(ticket)
}

/// The picker: one button per assignment of the course, and the timetable.
pub async fn picker(db: &SqlitePool, course_id: i64, ticket: &str) -> ApiResult<String> {
    let assignments = gdb::list_for_course(db, course_id).await?;
    let button = |value: &str, label: &str| {
        format!(
            "<li><form method=\"post\" action=\"/lti/deep-link\">\
             <input type=\"hidden\" name=\"ticket\" value=\"{}\">\
             <input type=\"hidden\" name=\"item\" value=\"{}\">\
             <button type=\"submit\">{}</button></form></li>",
            esc(ticket),
            esc(value),
            esc(label)
        )
    };
    let mut items: String = assignments
        .iter()
        .map(|a| {
            button(
                &format!("assignment:{}", a.id),
                &format!("Assignment: {}", a.spec.title),
            )
        })
        .collect();
    items.push_str(&button("timetable", "The rig timetable"));
    let none = if assignments.is_empty() {
        "<p>This course has no assignments in the lab yet: create one in the lab, then add it here.</p>"
    } else {
        ""
    };
    Ok(page(
        "Add the lab to the course",
        &format!("<h1>Add a lab item to the course</h1>{none}<ul id=\"lti-items\">{items}</ul>"),
    ))
}

/// The content item for a pick (`assignment:ID` or `timetable`).
async fn item(db: &SqlitePool, course_id: i64, pick: &str, lab_url: &str) -> ApiResult<Value> {
    let url = format!("{lab_url}/lti/launch");
    if pick == "timetable" {
        return Ok(json!({
            "type": "ltiResourceLink", "title": "Rig timetable", "url": url,
            "text": "Book time on the lab's rigs.",
            "custom": {"lab_page": "timetable"},
        }));
    }
    let id: i64 = pick
        .strip_prefix("assignment:")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| ApiError::validation("item", "pick an assignment or the timetable"))?;
    let a = gdb::get(db, id)
        .await?
        .filter(|a| a.course_id == course_id)
        .ok_or_else(|| ApiError::validation("item", "no such assignment in this course"))?;
    Ok(json!({
        "type": "ltiResourceLink", "title": a.spec.title, "url": url,
        "custom": {"assignment_id": id.to_string()},
        "lineItem": {"scoreMaximum": 100, "label": a.spec.title,
                     "resourceId": format!("cartpole-assignment-{id}"), "tag": "lab"},
    }))
}

/// Answer the platform: the page that posts the signed response (the ticket used up).
pub async fn respond(db: &SqlitePool, ticket: &str, pick: &str) -> ApiResult<String> {
    let row = store::take_deep_link(db, &sha256_hex(ticket)).await?;
    let Some(store::DeepLink {
        platform_id: pid,
        deployment_id: deployment,
        course_id: course,
        return_url,
        data,
        lab_url,
        expires_at: expires,
    }) = row
    else {
        return Err(refused(
            "ticket",
            "this choice was already sent, or it is not one the lab offered",
        ));
    };
    if expires < db::now() {
        return Err(refused(
            "ticket",
            "the choice took longer than 30 minutes: add the item again from the LMS",
        ));
    }
    let platform = super::platforms::get(db, pid)
        .await?
        .ok_or_else(|| refused("iss", "the LMS is no longer registered"))?;
    let item = item(db, course, pick, &lab_url).await?;
    let now = unix_now();
    let mut claims = json!({
        "iss": platform.client_id, "aud": [platform.issuer], "iat": now, "exp": now + 600,
        "nonce": random_token(), "azp": platform.client_id,
        super::claims::DEPLOYMENT_ID: deployment,
        super::claims::MESSAGE_TYPE: super::claims::DEEP_LINKING_RESPONSE,
        super::claims::VERSION: "1.3.0",
        super::claims::DL_CONTENT_ITEMS: [item],
    });
    if let Some(d) = data.and_then(|d| serde_json::from_str::<Value>(&d).ok()) {
        claims[super::claims::DL_DATA] = d;
    }
    let jwt = keys::sign(db, &claims).await?;
    Ok(autopost(&return_url, &[("JWT", &jwt)]))
}
