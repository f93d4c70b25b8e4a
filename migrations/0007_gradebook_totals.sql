-- The gradebook reads one narrow index: each attempt carries its current grade's
-- total, version and time (written with the grade, beside `grade_id`), so that a
-- whole assignment's attempts are read without touching the grade rows (about
-- 2.5 kB each, with their metrics and score).
ALTER TABLE attempts ADD COLUMN total REAL;
ALTER TABLE attempts ADD COLUMN grade_version INTEGER;
ALTER TABLE attempts ADD COLUMN graded_at TEXT;
UPDATE attempts SET
    total = (SELECT g.total FROM grades g WHERE g.id = attempts.grade_id),
    grade_version = (SELECT g.version FROM grades g WHERE g.id = attempts.grade_id),
    graded_at = (SELECT g.graded_at FROM grades g WHERE g.id = attempts.grade_id)
WHERE grade_id IS NOT NULL;
-- Covers the gradebook's query (by assignment, or by assignment and student).
CREATE INDEX attempts_gradebook ON attempts(assignment_id, student_id, number, job_id, total, grade_version, graded_at);
