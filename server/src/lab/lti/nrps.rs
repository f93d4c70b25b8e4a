//! Roster sync (LTI NRPS 2.0, section 2 "Membership service"): the members of the
//! LMS course, read from its context-memberships URL with a service token, page by
//! page (the `Link: <...>; rel="next"` header), become lab accounts (by platform
//! and `user_id`, as a launch's `sub`) and the course's students; a Learner the
//! LMS lists as Inactive or Deleted leaves the course. On demand
//! (`POST /api/lti/courses/{id}/roster-sync`) and every [`EVERY`].

use super::claims::SCOPE_NRPS;
use super::platforms;
use super::provision::account;
use super::roles::lab_role;
use super::service_token::{self, ServiceError};
use super::{read_json, Lti};
use super::{store, Service};
use crate::db;
use crate::lab::accounts::Role;
use crate::lab::error::{ApiError, ApiResult};
use serde::Serialize;
use serde_json::Value;
use sqlx::SqlitePool;
use std::time::Duration;

/// How often each course's roster is read again.
pub const EVERY: Duration = Duration::from_secs(6 * 3600);
/// Most pages and members read in one sync, and bytes per page.
const MAX_PAGES: usize = 100;
const MAX_MEMBERS: usize = 20_000;
const MAX_PAGE_BYTES: usize = 8 * 1024 * 1024;

/// What a sync did.
#[derive(Debug, Clone, Default, Serialize, utoipa::ToSchema)]
pub struct SyncReport {
    pub course_id: i64,
    /// Members the LMS listed.
    pub members: usize,
    /// Lab accounts made for them.
    pub created: usize,
    /// Students enrolled by this sync (new to the course).
    pub enrolled: usize,
    /// Students who left the course (Inactive or Deleted in the LMS).
    pub removed: usize,
    /// Members skipped: no user_id, or no role the lab knows.
    pub skipped: usize,
}

/// The `rel="next"` URL of a `Link` header.
pub fn next_link(header: &str) -> Option<String> {
    header.split(',').find_map(|part| {
        let (url, params) = part.split_once(';')?;
        params
            .split(';')
            .any(|p| matches!(p.trim(), "rel=\"next\"" | "rel=next"))
            .then(|| {
                url.trim()
                    .trim_start_matches('<')
                    .trim_end_matches('>')
                    .to_string()
            })
    })
}

async fn fetch_members(lti: &Lti, token: &str, url: &str) -> Result<Vec<Value>, ServiceError> {
    let mut members = Vec::new();
    let mut next = Some(url.to_string());
    for _ in 0..MAX_PAGES {
        let Some(u) = next.take() else { break };
        let resp = lti
            .http
            .get(&u)
            .bearer_auth(token)
            .header(
                "Accept",
                "application/vnd.ims.lti-nrps.v2.membershipcontainer+json",
            )
            .send()
            .await
            .map_err(|e| ServiceError::transient(format!("reading the roster: {e}")))?;
        let status = resp.status();
        if !status.is_success() {
            let text = resp.text().await.unwrap_or_default();
            return Err(ServiceError::from_status(
                "reading the roster",
                status,
                &text,
            ));
        }
        next = resp
            .headers()
            .get("link")
            .and_then(|v| v.to_str().ok())
            .and_then(next_link);
        let page = read_json(resp, MAX_PAGE_BYTES)
            .await
            .map_err(|e| ServiceError::transient(e.to_string()))?;
        let list = page["members"]
            .as_array()
            .ok_or_else(|| ServiceError::permanent("the roster has no `members` list"))?;
        members.extend(list.iter().cloned());
        if members.len() > MAX_MEMBERS {
            return Err(ServiceError::permanent(format!(
                "the roster lists more than {MAX_MEMBERS} members"
            )));
        }
    }
    Ok(members)
}

fn roles_of(m: &Value) -> Vec<String> {
    m["roles"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|r| r.as_str().map(String::from))
                .take(64)
                .collect()
        })
        .unwrap_or_default()
}

fn display(m: &Value) -> Option<String> {
    let s = |k: &str| m[k].as_str().map(String::from);
    s("name")
        .or_else(|| match (s("given_name"), s("family_name")) {
            (Some(g), Some(f)) => Some(format!("{g} {f}")),
            (g, _) => g,
        })
        .or_else(|| s("email").and_then(|e| e.split('@').next().map(String::from)))
}

/// Read the LMS roster of `course_id` and apply it.
pub async fn sync_course(lab: &Service, course_id: i64) -> ApiResult<SyncReport> {
    let Some((pid, url)) = store::context_of_course(&lab.db, course_id).await? else {
        return Err(ApiError::validation(
            "course",
            "this course is not linked to an LMS course",
        ));
    };
    let url = url.ok_or_else(|| {
        ApiError::validation(
            "course",
            "the LMS has not offered its roster service (NRPS) for this course",
        )
    })?;
    let platform = platforms::get(&lab.db, pid)
        .await?
        .ok_or_else(|| ApiError::internal("the course's LMS vanished"))?;
    let unavailable = |e: ServiceError| {
        ApiError::new(::http::StatusCode::BAD_GATEWAY, "lms_unavailable", e.reason)
            .with_field("course")
    };
    let token = service_token::token(&lab.lti, &lab.db, &platform, &[SCOPE_NRPS])
        .await
        .map_err(unavailable)?;
    let members = fetch_members(&lab.lti, &token, &url)
        .await
        .map_err(unavailable)?;
    apply(&lab.db, &platform, course_id, &members).await
}

async fn apply(
    db: &SqlitePool,
    p: &platforms::Platform,
    course_id: i64,
    members: &[Value],
) -> ApiResult<SyncReport> {
    let mut r = SyncReport {
        course_id,
        members: members.len(),
        ..Default::default()
    };
    let mut tx = crate::db::begin_write(db).await?;
    for m in members {
        let Some(sub) = m["user_id"]
            .as_str()
            .filter(|s| !s.is_empty() && s.len() <= 255)
        else {
            r.skipped += 1;
            continue;
        };
        let Ok(role) = lab_role(&roles_of(m)) else {
            r.skipped += 1;
            continue;
        };
        let active = m["status"].as_str().is_none_or(|s| s == "Active");
        if !active {
            let n = store::unenrol(&mut *tx, course_id, p.id, sub).await?;
            r.removed += n as usize;
            continue;
        }
        let (uid, created) =
            account(&mut tx, p.id, &p.issuer, sub, display(m).as_deref(), role).await?;
        r.created += usize::from(created);
        if role == Role::Student {
            r.enrolled += usize::from(store::enrol(&mut *tx, course_id, uid).await?);
        }
    }
    store::mark_synced(&mut *tx, course_id).await?;
    tx.commit().await?;
    Ok(r)
}

/// Sync every linked course whose roster is older than [`EVERY`], hourly.
pub fn spawn_schedule(lab: Service) {
    tokio::spawn(async move {
        loop {
            let before = db::fmt_time(
                time::OffsetDateTime::now_utc()
                    - time::Duration::try_from(EVERY).unwrap_or(time::Duration::HOUR),
            );
            let due = store::unsynced_courses(&lab.db, &before).await;
            for c in due.unwrap_or_default() {
                match sync_course(&lab, c).await {
                    Ok(r) => tracing::info!(
                        "LTI roster of course {c}: {} members, {} new",
                        r.members,
                        r.created
                    ),
                    Err(e) => tracing::warn!("LTI roster of course {c}: {e}"),
                }
            }
            tokio::time::sleep(Duration::from_secs(3600)).await;
        }
    });
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_next_page_comes_from_the_link_header() {
        let h = r#"<https://lms/m?p=1>; rel="prev", <https://lms/m?p=3>; rel="next""#;
        assert_eq!(super::next_link(h).as_deref(), Some("https://lms/m?p=3"));
        assert_eq!(super::next_link(r#"<https://lms/m?p=1>; rel="prev""#), None);
    }
}
