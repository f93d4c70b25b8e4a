-- Rigs on other machines (docs/agent-protocol.md): a rig may be attached through a
-- rig agent that dials in, rather than to this server's own USB port.

-- Where a rig is attached: `local` (this server drives it) or `agent` (a rig agent
-- on another machine drives it; `backend` is then what the agent announced).
ALTER TABLE rigs ADD COLUMN attached TEXT NOT NULL DEFAULT 'local'
    CHECK (attached IN ('local', 'agent'));

-- Rig tokens: each lets one agent serve one rig, and grants nothing else. Only the
-- SHA-256 of the secret is stored. A revoked token stays listed.
CREATE TABLE rig_tokens (
    id            INTEGER PRIMARY KEY,
    rig           TEXT NOT NULL CHECK (length(rig) BETWEEN 1 AND 64),
    secret_sha256 TEXT NOT NULL UNIQUE,
    created_at    TEXT NOT NULL,
    last_used_at  TEXT,
    revoked_at    TEXT
);
CREATE INDEX rig_tokens_live ON rig_tokens(rig) WHERE revoked_at IS NULL;
