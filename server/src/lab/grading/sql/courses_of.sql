SELECT c.id AS "id!", c.instructor_id FROM course_members m JOIN courses c ON c.id = m.course_id
    WHERE m.user_id = ? ORDER BY c.id
