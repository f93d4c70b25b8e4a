SELECT t.id AS "attempt_id!", g.id AS "id!", g.version, g.total, g.metrics_json, g.score_json, g.error, g.note, g.graded_at
    FROM attempts t JOIN grades g ON g.id = t.grade_id WHERE t.id IN (SELECT value FROM json_each(?1))
