//! The launch (LTI 1.3 Core section 5.1, IMS Security Framework 5.1.1): the
//! platform's third-party login initiation, the lab's OIDC authentication request
//! with a fresh `state` and `nonce`, and the id_token verified on its return:
//! the signature against the platform's key set, `iss`, `aud` (and `azp`), `exp`,
//! the nonce (once only) and state, the deployment, the message and its roles.
//! Nothing is written here but the state's use: what a launch creates is
//! `provision`'s, after every check passed.

use super::claims::{self, IdToken};
use super::platforms::{self, Platform};
use super::{check_url, random_token, refused, roles, store, Lti};
use crate::db;
use crate::lab::accounts::Role;
use crate::lab::error::ApiResult;
use jsonwebtoken::errors::ErrorKind;
use jsonwebtoken::{Algorithm, Validation};
use sqlx::SqlitePool;
use std::collections::HashMap;

/// How long a login may take between initiation and launch.
pub const STATE_LIFE: time::Duration = time::Duration::minutes(10);
/// Clock skew allowed on `exp` (seconds).
pub const LEEWAY_S: u64 = 30;
/// Longest parameter or token read.
pub const MAX_PARAM: usize = 2048;
pub const MAX_ID_TOKEN: usize = 64 * 1024;
/// Logins in progress (and used ones not yet forgotten) kept at most: a flood of
/// login initiations cannot grow the table without bound.
pub const MAX_OPEN_LOGINS: i64 = 100_000;

/// A parameter of a form or query, bounded; `Err` names it.
pub fn param<'a>(
    p: &'a HashMap<String, String>,
    name: &str,
    max: usize,
) -> ApiResult<Option<&'a str>> {
    match p.get(name).map(|s| s.trim()) {
        None | Some("") => Ok(None),
        Some(s) if s.len() > max => Err(refused(name, format!("longer than {max} bytes"))),
        Some(s) => Ok(Some(s)),
    }
}

fn required<'a>(p: &'a HashMap<String, String>, name: &str) -> ApiResult<&'a str> {
    param(p, name, MAX_PARAM)?
        .ok_or_else(|| refused(name, format!("the login initiation lacks `{name}`")))
}

/// Answer a login initiation (GET or POST `/lti/login`): the URL of the
/// platform's authorisation endpoint to send the browser to. `launch_url` is the
/// lab's `/lti/launch`, where the platform posts the id_token.
pub async fn begin_login(
    db: &SqlitePool,
    p: &HashMap<String, String>,
    launch_url: &str,
) -> ApiResult<String> {
    let iss = required(p, "iss")?;
    let login_hint = required(p, "login_hint")?;
    let target = required(p, "target_link_uri")?;
    check_url("target_link_uri", target).map_err(|e| refused("target_link_uri", e.reason))?;
    let platform = platforms::find(db, iss, param(p, "client_id", MAX_PARAM)?).await?;
    if let Some(d) = param(p, "lti_deployment_id", MAX_PARAM)? {
        if !platforms::has_deployment(db, platform.id, d).await? {
            return Err(unknown_deployment(d));
        }
    }
    let (state, nonce) = (random_token(), random_token());
    // Logins older than their life are of no use: forget them as new ones come.
    let stale = db::fmt_time(time::OffsetDateTime::now_utc() - STATE_LIFE * 6);
    store::forget_states(db, &stale).await?;
    let open = store::count_states(db).await?;
    if open >= MAX_OPEN_LOGINS {
        return Err(crate::lab::error::ApiError::new(
            ::http::StatusCode::SERVICE_UNAVAILABLE,
            "busy",
            "too many logins in progress: try again in a few minutes",
        ));
    }
    store::insert_state(db, &state, &nonce, platform.id).await?;
    let mut url = url::Url::parse(&platform.auth_url)
        .map_err(|e| crate::lab::error::ApiError::internal(format!("stored auth_url: {e}")))?;
    {
        let mut q = url.query_pairs_mut();
        q.append_pair("scope", "openid")
            .append_pair("response_type", "id_token")
            .append_pair("response_mode", "form_post")
            .append_pair("prompt", "none")
            .append_pair("client_id", &platform.client_id)
            .append_pair("redirect_uri", launch_url)
            .append_pair("login_hint", login_hint)
            .append_pair("state", &state)
            .append_pair("nonce", &nonce);
        if let Some(h) = param(p, "lti_message_hint", MAX_PARAM)? {
            q.append_pair("lti_message_hint", h);
        }
    }
    Ok(url.into())
}

fn unknown_deployment(d: &str) -> crate::lab::error::ApiError {
    refused(
        "deployment_id",
        format!("the deployment `{d}` of this LMS is not registered with the lab (an admin adds it with `cartpole-lab lti add-platform ... --deployment-id {d}`)"),
    )
}

/// A launch that passed every check.
#[derive(Debug, Clone)]
pub struct Verified {
    pub platform: Platform,
    pub token: IdToken,
    pub sub: String,
    pub deployment_id: String,
    pub context: claims::Context,
    pub role: Role,
    pub deep_linking: bool,
}

/// Take the state: known, not expired, not used before. Marks it used.
async fn take_state(db: &SqlitePool, state: &str) -> ApiResult<(String, i64)> {
    let Some((nonce, platform, created, used)) = store::state(db, state).await? else {
        return Err(refused("state", "the launch's state is not one the lab issued (or it expired): open the link again from the LMS"));
    };
    if used.is_some() {
        return Err(refused(
            "nonce",
            "this launch was already used: a replayed id_token (its nonce is single-use)",
        ));
    }
    let age = db::parse_time(&created).map(|t| time::OffsetDateTime::now_utc() - t);
    if age.is_none_or(|a| a > STATE_LIFE) {
        return Err(refused(
            "state",
            "the login took longer than 10 minutes: open the link again from the LMS",
        ));
    }
    if !store::use_state(db, state).await? {
        return Err(refused(
            "nonce",
            "this launch was already used: a replayed id_token (its nonce is single-use)",
        ));
    }
    Ok((nonce, platform))
}

/// The signature, `iss`, `aud` and `exp` of the id_token, by jsonwebtoken.
async fn decode(lti: &Lti, platform: &Platform, id_token: &str) -> ApiResult<IdToken> {
    let header = jsonwebtoken::decode_header(id_token)
        .map_err(|e| refused("id_token", format!("not a JWT: {e}")))?;
    if header.alg != Algorithm::RS256 {
        return Err(refused(
            "alg",
            format!(
                "the id_token is signed with {:?}; LTI 1.3 requires RS256",
                header.alg
            ),
        ));
    }
    let kid = header
        .kid
        .ok_or_else(|| refused("kid", "the id_token's header names no key (kid)"))?;
    let key = lti.jwks.key(&lti.http, &platform.jwks_url, &kid).await?;
    let mut v = Validation::new(Algorithm::RS256);
    v.set_issuer(&[&platform.issuer]);
    v.set_audience(&[&platform.client_id]);
    v.set_required_spec_claims(&["exp", "iss", "aud", "sub"]);
    v.leeway = LEEWAY_S;
    let data = jsonwebtoken::decode::<IdToken>(id_token, &key, &v).map_err(|e| match e.kind() {
        ErrorKind::InvalidSignature => refused(
            "signature",
            "the id_token's signature does not match the platform's key",
        ),
        ErrorKind::ExpiredSignature => refused("exp", "the id_token has expired"),
        ErrorKind::InvalidIssuer => refused(
            "iss",
            format!(
                "the id_token's issuer is not `{}`, the platform this login began with",
                platform.issuer
            ),
        ),
        ErrorKind::InvalidAudience => refused(
            "aud",
            format!(
                "the id_token is not addressed to the lab's client id `{}`",
                platform.client_id
            ),
        ),
        ErrorKind::MissingRequiredClaim(c) => refused(c, format!("the id_token lacks `{c}`")),
        ErrorKind::Json(j) => refused("id_token", format!("a claim has the wrong shape: {j}")),
        _ => refused("id_token", format!("the id_token was refused: {e}")),
    })?;
    Ok(data.claims)
}

/// Verify a launch (`POST /lti/launch`, the form fields `id_token` and `state`).
pub async fn verify(
    lti: &Lti,
    db: &SqlitePool,
    p: &HashMap<String, String>,
) -> ApiResult<Verified> {
    if let Some(e) = param(p, "error", MAX_PARAM)? {
        let why = param(p, "error_description", MAX_PARAM)?.unwrap_or("");
        return Err(refused(
            "error",
            format!("the LMS refused the login: {e} {why}"),
        ));
    }
    let state =
        param(p, "state", MAX_PARAM)?.ok_or_else(|| refused("state", "the launch has no state"))?;
    let id_token = param(p, "id_token", MAX_ID_TOKEN)?
        .ok_or_else(|| refused("id_token", "the launch has no id_token"))?;
    let (nonce, platform_id) = take_state(db, state).await?;
    let platform = platforms::get(db, platform_id).await?.ok_or_else(|| {
        refused(
            "iss",
            "the platform this login began with is no longer registered",
        )
    })?;
    let t = decode(lti, &platform, id_token).await?;
    check_claims(db, platform, t, &nonce).await
}

async fn check_claims(
    db: &SqlitePool,
    platform: Platform,
    t: IdToken,
    nonce: &str,
) -> ApiResult<Verified> {
    if t.several_audiences() && t.azp.as_deref() != Some(platform.client_id.as_str()) {
        return Err(refused(
            "azp",
            "the id_token has several audiences and its azp is not the lab",
        ));
    }
    if t.nonce.as_deref() != Some(nonce) {
        return Err(refused(
            "nonce",
            "the id_token's nonce is not the one of this login",
        ));
    }
    if t.version.as_deref() != Some("1.3.0") {
        return Err(refused("version", "the launch is not LTI 1.3.0"));
    }
    let deep_linking = match t.message_type.as_deref() {
        Some(claims::RESOURCE_LINK_REQUEST) => false,
        Some(claims::DEEP_LINKING_REQUEST) => true,
        other => {
            return Err(refused(
                "message_type",
                format!(
                    "the lab takes resource-link and deep-linking launches, not {}",
                    other.unwrap_or("none")
                ),
            ))
        }
    };
    let deployment_id = t
        .deployment_id
        .clone()
        .ok_or_else(|| refused("deployment_id", "the launch names no deployment"))?;
    if !platforms::has_deployment(db, platform.id, &deployment_id).await? {
        return Err(unknown_deployment(&deployment_id));
    }
    let sub = t
        .sub
        .clone()
        .filter(|s| !s.is_empty() && s.len() <= 255)
        .ok_or_else(|| {
            refused(
                "sub",
                "the launch names no user (sub), or one longer than 255 bytes",
            )
        })?;
    let claimed = t.roles.clone().unwrap_or_default();
    if claimed.len() > roles::MAX_ROLES {
        return Err(refused(
            "roles",
            format!("more than {} roles", roles::MAX_ROLES),
        ));
    }
    let role = roles::lab_role(&claimed).map_err(|e| refused("roles", e.to_string()))?;
    let context = t
        .context
        .clone()
        .filter(|c| !c.id.is_empty() && c.id.len() <= 255)
        .ok_or_else(|| refused("context", "the launch names no course (context claim)"))?;
    if !deep_linking
        && t.resource_link
            .as_ref()
            .is_none_or(|r| r.id.is_empty() || r.id.len() > 255)
    {
        return Err(refused(
            "resource_link",
            "the launch names no resource link",
        ));
    }
    if deep_linking {
        if role != Role::Instructor {
            return Err(refused(
                "roles",
                "only an instructor places the lab's items in a course",
            ));
        }
        let dl = t.deep_linking.as_ref().ok_or_else(|| {
            refused(
                "deep_linking_settings",
                "a deep-linking launch without its settings",
            )
        })?;
        check_url("deep_link_return_url", &dl.deep_link_return_url)
            .map_err(|e| refused("deep_link_return_url", e.reason))?;
    }
    Ok(Verified {
        platform,
        sub,
        deployment_id,
        context,
        role,
        deep_linking,
        token: t,
    })
}
