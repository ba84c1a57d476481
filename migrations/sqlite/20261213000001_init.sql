-- Studies, their trials and per-trial plot artifacts.
CREATE TABLE IF NOT EXISTS studies (
    id            INTEGER PRIMARY KEY AUTOINCREMENT,
    name          TEXT NOT NULL,
    spec          TEXT NOT NULL,             -- the StudySpec as submitted (JSON)
    state         TEXT NOT NULL,             -- WAITING | RUNNING | COMPLETE | CANCELLED | FAIL
    created_at    TEXT NOT NULL,
    started_at    TEXT,
    finished_at   TEXT,
    trials_total  INTEGER NOT NULL,
    trials_done   INTEGER NOT NULL DEFAULT 0,
    trials_failed INTEGER NOT NULL DEFAULT 0
);

CREATE TABLE IF NOT EXISTS trials (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    study_id     INTEGER NOT NULL REFERENCES studies(id),
    number       INTEGER NOT NULL,
    params       TEXT NOT NULL,              -- {"name": {"value": v, "distribution": ...}}
    state        TEXT NOT NULL,              -- WAITING | RUNNING | COMPLETE | FAIL
    metrics      TEXT,                       -- {"te_rms_um": ...}
    error        TEXT,
    wall_ms      REAL,
    started_at   TEXT,
    finished_at  TEXT,
    heartbeat_at TEXT,
    worker       TEXT,
    UNIQUE (study_id, number)
);
CREATE INDEX IF NOT EXISTS trials_by_state ON trials (study_id, state);

CREATE TABLE IF NOT EXISTS artifacts (
    trial_id    INTEGER PRIMARY KEY REFERENCES trials(id),
    te_peaks    TEXT NOT NULL,
    accel_peaks TEXT NOT NULL,
    te_trace    TEXT NOT NULL,
    te_spectrum TEXT NOT NULL
);
