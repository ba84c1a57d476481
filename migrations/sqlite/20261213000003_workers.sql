-- Distributed workers: how often a trial was claimed (for the retry limit),
-- and the workers themselves with their heartbeat.
ALTER TABLE trials ADD COLUMN attempts INTEGER NOT NULL DEFAULT 0;
UPDATE trials SET attempts = 1 WHERE state <> 'WAITING';
-- Claims take the lowest waiting numbers of the oldest study; the reaper
-- scans the running ones.
CREATE INDEX IF NOT EXISTS trials_claim ON trials (state, study_id, number);

CREATE TABLE IF NOT EXISTS workers (
    name         TEXT PRIMARY KEY,
    host         TEXT NOT NULL,
    pid          INTEGER NOT NULL,
    threads      INTEGER NOT NULL,
    started_at   TEXT NOT NULL,
    heartbeat_at TEXT NOT NULL,
    -- The heartbeat deadline this worker declared, s.
    stale_after_s REAL NOT NULL DEFAULT 30,
    trials_done  INTEGER NOT NULL DEFAULT 0
);
