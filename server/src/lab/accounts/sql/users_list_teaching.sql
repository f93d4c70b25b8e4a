SELECT u.id AS "id!", u.name, u.role, u.created_at FROM users u
    WHERE u.id > ?2 AND (u.id = ?1
       OR u.id IN (SELECT m.user_id FROM courses c JOIN course_members m ON m.course_id = c.id
                   WHERE c.instructor_id = ?1)
       OR (u.role = 'student' AND NOT EXISTS (SELECT 1 FROM course_members n WHERE n.user_id = u.id)))
    ORDER BY u.id LIMIT ?3
