-- Security hardening: credentials expire, are revocable and record their last use.

-- When a session or token was last used, to the minute (NULL: never).
ALTER TABLE credentials ADD COLUMN last_used_at TEXT;

-- Tokens made before tokens expired get the default lifetime (90 days) from now,
-- in the stored time format (`2026-12-12T09:30:00.000Z`).
UPDATE credentials SET expires_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now', '+90 days')
    WHERE expires_at IS NULL;

-- A user's tokens (the list) and the expiry sweep.
CREATE INDEX credentials_by_user ON credentials(user_id, kind, id);
CREATE INDEX credentials_by_expiry ON credentials(expires_at);

-- When a student joined a course (NULL: before this was recorded). An instructor
-- sees a student's practice runs only from the time the student joined one of the
-- instructor's courses, and attempts only of the instructor's own assignments.
ALTER TABLE course_members ADD COLUMN enrolled_at TEXT;
