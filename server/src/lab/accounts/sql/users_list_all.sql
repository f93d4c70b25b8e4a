SELECT id AS "id!", name, role, created_at FROM users WHERE id > ?1 ORDER BY id LIMIT ?2
