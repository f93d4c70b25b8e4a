-- LTI 1.3 (docs/lti.md): the LMS platforms registered with the lab, the tool's own
-- key pairs, the launches in flight, and what an LMS's users, courses, links and
-- grades map to in the lab.

-- A registered LMS: its issuer and the client id it gave the lab, and its OIDC
-- authorisation, OAuth2 token and key-set URLs.
CREATE TABLE lti_platforms (
    id         INTEGER PRIMARY KEY,
    issuer     TEXT NOT NULL,
    client_id  TEXT NOT NULL,
    auth_url   TEXT NOT NULL,
    token_url  TEXT NOT NULL,
    jwks_url   TEXT NOT NULL,
    created_at TEXT NOT NULL,
    UNIQUE (issuer, client_id)
);

-- The deployments of the tool the lab accepts launches from, per platform.
CREATE TABLE lti_deployments (
    platform_id   INTEGER NOT NULL REFERENCES lti_platforms(id) ON DELETE CASCADE,
    deployment_id TEXT NOT NULL,
    PRIMARY KEY (platform_id, deployment_id)
);

-- The tool's RSA key pairs (PKCS#8 PEM). The newest unretired one signs; retired
-- ones stay in the published key set for a grace period, so that an LMS holding a
-- token signed by the previous key can still check it.
CREATE TABLE lti_keys (
    kid         TEXT PRIMARY KEY,
    private_pem TEXT NOT NULL,
    public_jwk  TEXT NOT NULL,
    created_at  TEXT NOT NULL,
    retired_at  TEXT
);

-- A login initiation: the state and nonce the lab sent to the platform. Used once
-- (used_at set), so that a replayed launch is recognised and refused.
CREATE TABLE lti_states (
    state       TEXT PRIMARY KEY,
    nonce       TEXT NOT NULL UNIQUE,
    platform_id INTEGER NOT NULL REFERENCES lti_platforms(id) ON DELETE CASCADE,
    created_at  TEXT NOT NULL,
    used_at     TEXT
);
CREATE INDEX lti_states_by_time ON lti_states(created_at);

-- An LMS user's lab account, by (platform, sub).
CREATE TABLE lti_users (
    platform_id INTEGER NOT NULL REFERENCES lti_platforms(id) ON DELETE CASCADE,
    sub         TEXT NOT NULL,
    user_id     INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    PRIMARY KEY (platform_id, sub)
);
CREATE INDEX lti_users_by_user ON lti_users(user_id);

-- An LMS course (context) and the lab course it maps to, with the roster service.
CREATE TABLE lti_contexts (
    platform_id     INTEGER NOT NULL REFERENCES lti_platforms(id) ON DELETE CASCADE,
    context_id      TEXT NOT NULL,
    course_id       INTEGER NOT NULL UNIQUE REFERENCES courses(id) ON DELETE CASCADE,
    deployment_id   TEXT NOT NULL,
    memberships_url TEXT,
    synced_at       TEXT,
    PRIMARY KEY (platform_id, context_id)
);

-- A link in an LMS course (resource link) and what it opens; its AGS line item.
CREATE TABLE lti_links (
    id               INTEGER PRIMARY KEY,
    platform_id      INTEGER NOT NULL REFERENCES lti_platforms(id) ON DELETE CASCADE,
    resource_link_id TEXT NOT NULL,
    course_id        INTEGER NOT NULL REFERENCES courses(id) ON DELETE CASCADE,
    assignment_id    INTEGER REFERENCES assignments(id) ON DELETE CASCADE,
    lineitem_url     TEXT,
    lab_url          TEXT NOT NULL,
    UNIQUE (platform_id, resource_link_id)
);
CREATE INDEX lti_links_by_assignment ON lti_links(assignment_id);

-- A one-time code that turns a verified launch into a session inside the LMS's
-- iframe (where the lab's cookie is a third-party one and is not sent). Only its
-- SHA-256 is kept; it lasts a minute and is used once.
CREATE TABLE lti_launch_codes (
    code_sha256 TEXT PRIMARY KEY,
    user_id     INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    expires_at  TEXT NOT NULL
);

-- A deep-linking request in progress: what the lab must answer and where.
CREATE TABLE lti_deep_links (
    ticket_sha256 TEXT PRIMARY KEY,
    platform_id   INTEGER NOT NULL REFERENCES lti_platforms(id) ON DELETE CASCADE,
    deployment_id TEXT NOT NULL,
    course_id     INTEGER NOT NULL REFERENCES courses(id) ON DELETE CASCADE,
    return_url    TEXT NOT NULL,
    data          TEXT,
    lab_url       TEXT NOT NULL,
    expires_at    TEXT NOT NULL
);

-- Grade passback: the score of one student on one line item, kept until the LMS
-- has it. A newer grade replaces the value; the state says where it is.
CREATE TABLE lti_scores (
    id            INTEGER PRIMARY KEY,
    link_id       INTEGER NOT NULL REFERENCES lti_links(id) ON DELETE CASCADE,
    user_id       INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    score_given   REAL NOT NULL,
    score_maximum REAL NOT NULL,
    comment       TEXT NOT NULL,
    timestamp     TEXT NOT NULL,
    state         TEXT NOT NULL CHECK (state IN ('pending', 'sent', 'failed')),
    tries         INTEGER NOT NULL DEFAULT 0,
    next_try_at   TEXT NOT NULL,
    last_error    TEXT,
    sent_at       TEXT,
    UNIQUE (link_id, user_id)
);
CREATE INDEX lti_scores_due ON lti_scores(state, next_try_at);
