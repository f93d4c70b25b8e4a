SELECT u.id AS "id!", u.name FROM course_members m JOIN users u ON u.id = m.user_id
    WHERE m.course_id = ? AND u.role = 'student' ORDER BY u.name
