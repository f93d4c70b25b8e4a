-- A semester's data: the indexes every list query needs, grades read without a
-- per-attempt subquery, and recordings in the column codec.

-- Who teaches whom, from the member's side (the instructor's visibility check and
-- the job list's filter) and from the instructor's.
CREATE INDEX course_members_by_user ON course_members(user_id, course_id);
CREATE INDEX courses_by_instructor ON courses(instructor_id, id);

-- An admin's job list filtered by status, newest first.
CREATE INDEX jobs_by_status ON jobs(status, id);

-- An assignment's attempts in submission order, a page at a time.
CREATE INDEX attempts_by_assignment ON attempts(assignment_id, id);

-- The attempt's current grade (its newest grade row), kept on write so that the
-- gradebook reads one row per attempt.
ALTER TABLE attempts ADD COLUMN grade_id INTEGER;
UPDATE attempts SET grade_id = (SELECT MAX(g.id) FROM grades g WHERE g.attempt_id = attempts.id);

-- Recordings: `blob` holds the CSV in the codec `codec` names. Rows written before
-- this migration are `csv-deflate` (the CSV deflated); the server rewrites them to
-- `cpr1` (server::lab::jobs::recording_codec) in batches at start-up.
ALTER TABLE recordings RENAME COLUMN csv_deflate TO blob;
ALTER TABLE recordings ADD COLUMN codec TEXT NOT NULL DEFAULT 'csv-deflate';
CREATE INDEX recordings_by_codec ON recordings(codec) WHERE codec != 'cpr1';
