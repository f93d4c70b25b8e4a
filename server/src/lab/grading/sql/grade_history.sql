SELECT attempt_id, id AS "id!", version, total, error, graded_at FROM grades
    WHERE attempt_id IN (SELECT value FROM json_each(?1)) ORDER BY attempt_id, id
