//! What a verified launch creates or updates, in one transaction: the LMS user's
//! lab account (by platform and `sub`, made on first launch, never with a usable
//! password), the course its context maps to (made by the first instructor who
//! launches from it), the student's membership, and the resource link with its
//! assignment and AGS line item. Then a one-time code that the page in the LMS's
//! iframe exchanges for a session (docs/lti.md, "Inside the LMS's iframe").

use super::launch::Verified;
use super::{random_token, refused, store};
use crate::db;
use crate::lab::accounts::credentials::sha256_hex;
use crate::lab::accounts::Role;
use crate::lab::courses;
use crate::lab::error::{ApiError, ApiResult};
use sqlx::{Sqlite, SqlitePool, Transaction};

/// The password hash of an LMS account: not a PHC string, so no password matches.
pub const NO_PASSWORD: &str = "!lti: signs in through its LMS";
/// How long a launch code is good for.
pub const CODE_LIFE: time::Duration = time::Duration::seconds(60);

/// What a launch leads to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Opens {
    Assignment(i64),
    Timetable,
    Course,
}

/// Where the launch lands.
#[derive(Debug, Clone)]
pub struct Landing {
    pub user_id: i64,
    pub role: Role,
    pub course_id: i64,
    pub opens: Opens,
}

impl Landing {
    /// The web UI's address (its hash route) for this landing.
    pub fn path(&self) -> String {
        let staff = self.role != Role::Student;
        match (&self.opens, staff) {
            (Opens::Assignment(a), false) => format!("/new?assignment={a}"),
            (Opens::Assignment(a), true) => format!("/gradebook?assignment={a}"),
            (Opens::Timetable, true) => "/timetable".into(),
            (Opens::Timetable, false) => "/rigs".into(),
            (Opens::Course, true) => "/assignments".into(),
            (Opens::Course, false) => "/".into(),
        }
    }
}

/// A lab user name for an LMS user: their LMS name made safe, and a short hash of
/// (issuer, sub) so that two LMS users of one name stay apart.
pub fn user_name(issuer: &str, sub: &str, display: Option<&str>, long: bool) -> String {
    let base: String = display
        .unwrap_or("")
        .chars()
        .map(|c| if c.is_whitespace() { '.' } else { c })
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
        .take(40)
        .collect();
    let base = if base.trim_matches('.').is_empty() {
        "lti".to_string()
    } else {
        base
    };
    let h = sha256_hex(&format!("{issuer}\n{sub}"));
    format!("{base}-{}", &h[..if long { 16 } else { 6 }])
}

/// The lab account of (platform, sub), made if new; an instructor role in any
/// course makes the account an instructor (never the other way).
pub async fn account(
    tx: &mut Transaction<'_, Sqlite>,
    platform: i64,
    issuer: &str,
    sub: &str,
    display: Option<&str>,
    role: Role,
) -> ApiResult<(i64, bool)> {
    if let Some((id, have)) = store::account_of(&mut **tx, platform, sub).await? {
        if role == Role::Instructor && have == Role::Student.as_str() {
            store::make_instructor(&mut **tx, id).await?;
        }
        return Ok((id, false));
    }
    let mut id = None;
    for long in [false, true] {
        let name = user_name(issuer, sub, display, long);
        id = store::insert_account(&mut **tx, &name, role.as_str(), NO_PASSWORD).await?;
        if id.is_some() {
            break;
        }
    }
    let id = id.ok_or_else(|| ApiError::internal("no free user name for an LMS user"))?;
    store::insert_lti_user(&mut **tx, platform, sub, id).await?;
    Ok((id, true))
}

/// The lab course of an LMS context, if it has one.
pub async fn mapped_course(
    db: &SqlitePool,
    platform: i64,
    context: &str,
) -> ApiResult<Option<i64>> {
    store::mapped_course(db, platform, context).await
}

/// What the launch opens, checked against the course (before anything is written).
async fn opens(db: &SqlitePool, v: &Verified, course: Option<i64>) -> ApiResult<Opens> {
    if v.token.custom("lab_page").as_deref() == Some("timetable") {
        return Ok(Opens::Timetable);
    }
    let Some(a) = v.token.custom("assignment_id") else {
        return Ok(Opens::Course);
    };
    let id: i64 = a.parse().map_err(|_| {
        refused(
            "custom.assignment_id",
            format!("`{a}` is not an assignment id"),
        )
    })?;
    match (store::assignment_course(db, id).await?, course) {
        (Some(c), Some(mine)) if c == mine => Ok(Opens::Assignment(id)),
        _ => Err(refused(
            "custom.assignment_id",
            format!("the lab has no assignment {id} in this course"),
        )),
    }
}

/// Apply a verified launch: account, course, membership, link. `lab_url` is the
/// lab's public origin (links in scores and content items point there).
pub async fn apply(db: &SqlitePool, v: &Verified, lab_url: &str) -> ApiResult<Landing> {
    let pid = v.platform.id;
    let course = mapped_course(db, pid, &v.context.id).await?;
    if course.is_none() && v.role != Role::Instructor {
        return Err(refused(
            "context",
            "this course is not set up in the lab yet: its instructor opens the lab from the course first",
        ));
    }
    let opens = if v.deep_linking {
        Opens::Course
    } else {
        opens(db, v, course).await?
    };
    let mut tx = crate::db::begin_write(db).await?;
    let display = v.token.display_name();
    let (user_id, _) = account(
        &mut tx,
        pid,
        &v.platform.issuer,
        &v.sub,
        display.as_deref(),
        v.role,
    )
    .await?;
    let memberships = v
        .token
        .nrps
        .as_ref()
        .map(|n| n.context_memberships_url.clone());
    let course_id = match course {
        Some(c) => {
            store::update_memberships_url(&mut *tx, c, memberships.as_deref()).await?;
            c
        }
        None => {
            let ctx = &v.context;
            let name: String = ctx
                .title
                .clone()
                .or_else(|| ctx.label.clone())
                .unwrap_or_else(|| format!("LMS course {}", ctx.id))
                .chars()
                .filter(|c| !c.is_control())
                .take(200)
                .collect();
            let name = if name.trim().is_empty() {
                "LMS course".to_string()
            } else {
                name
            };
            let c = courses::store::insert(&mut *tx, user_id, name.trim()).await?;
            store::insert_context(
                &mut *tx,
                pid,
                &ctx.id,
                c,
                &v.deployment_id,
                memberships.as_deref(),
            )
            .await?;
            c
        }
    };
    if v.role == Role::Student {
        store::enrol(&mut *tx, course_id, user_id).await?;
    }
    if let Some(link) = &v.token.resource_link {
        let assignment = match opens {
            Opens::Assignment(a) => Some(a),
            _ => None,
        };
        let lineitem = v.token.ags.as_ref().and_then(|a| a.lineitem.clone());
        store::upsert_link(
            &mut *tx,
            pid,
            &link.id,
            course_id,
            assignment,
            lineitem.as_deref(),
            lab_url,
        )
        .await?;
    }
    tx.commit().await?;
    Ok(Landing {
        user_id,
        role: if v.role == Role::Instructor {
            Role::Instructor
        } else {
            Role::Student
        },
        course_id,
        opens,
    })
}

/// A one-time code for `user_id`, good for [`CODE_LIFE`].
pub async fn issue_code(db: &SqlitePool, user_id: i64) -> ApiResult<String> {
    let code = random_token();
    let expires = db::fmt_time(time::OffsetDateTime::now_utc() + CODE_LIFE);
    store::forget_expired_codes(db).await?;
    store::insert_code(db, &sha256_hex(&code), user_id, &expires).await?;
    Ok(code)
}

/// Use a launch code: the user it was issued to, if it is good (once only).
pub async fn redeem_code(db: &SqlitePool, code: &str) -> ApiResult<i64> {
    match store::take_code(db, &sha256_hex(code)).await? {
        Some((uid, exp)) if exp > db::now() => Ok(uid),
        Some(_) => Err(ApiError::unauthorized(
            "the launch code expired: open the link in the LMS again",
        )
        .with_field("code")),
        None => Err(
            ApiError::unauthorized("the launch code is not valid (each is used once)")
                .with_field("code"),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn user_names_are_valid_and_apart() {
        let a = user_name("https://lms", "1", Some("Ada Lovelace"), false);
        let b = user_name("https://lms", "2", Some("Ada Lovelace"), false);
        assert!(a.starts_with("Ada.Lovelace-") && a != b, "{a} {b}");
        crate::lab::accounts::users::validate_name("n", &a).unwrap();
        let c = user_name("https://lms", "3", Some("<>李"), true);
        assert!(c.starts_with("lti-") && c.len() == 20, "{c}");
        crate::lab::accounts::users::validate_name("n", &c).unwrap();
    }
}
