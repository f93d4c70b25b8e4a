SELECT t.id AS "id!", t.assignment_id, t.student_id, u.name AS student, t.number, t.job_id,
    j.status AS "job_status?", t.submitted_at
    FROM attempts t JOIN users u ON u.id = t.student_id LEFT JOIN jobs j ON j.id = t.job_id
    WHERE t.job_id = ?1 AND t.assignment_id = ?2 AND (?3 IS NULL OR t.student_id = ?3)
