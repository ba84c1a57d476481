-- Grade comparisons, stored with their spec and result.
CREATE TABLE IF NOT EXISTS grade_comparisons (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    name       TEXT NOT NULL,
    spec       TEXT NOT NULL,
    result     TEXT NOT NULL,
    created_at TEXT NOT NULL
);
