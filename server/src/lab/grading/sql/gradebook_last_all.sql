SELECT t.student_id AS "student_id!: i64", COUNT(*) AS "attempts!: i64",
    MAX(CASE WHEN t.total IS NOT NULL THEN t.number END) AS "number?: i64",
    t.job_id AS "job_id?: i64", t.total AS "total?: f64", t.grade_version AS "version?: i64",
    t.graded_at AS "graded_at?: String"
FROM attempts t INDEXED BY attempts_gradebook WHERE t.assignment_id = ?1 GROUP BY t.student_id
