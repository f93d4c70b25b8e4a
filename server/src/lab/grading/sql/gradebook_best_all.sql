WITH b AS (SELECT t.student_id, COUNT(*) AS n, MAX(t.total) AS best
    FROM attempts t INDEXED BY attempts_gradebook WHERE t.assignment_id = ?1 GROUP BY t.student_id)
SELECT b.student_id AS "student_id!: i64", b.n AS "attempts!: i64", MIN(t.number) AS "number?: i64",
    t.job_id AS "job_id?: i64", t.total AS "total?: f64", t.grade_version AS "version?: i64",
    t.graded_at AS "graded_at?: String"
FROM b LEFT JOIN attempts t INDEXED BY attempts_gradebook
    ON t.assignment_id = ?1 AND t.student_id = b.student_id AND t.total = b.best
GROUP BY b.student_id
