-- Each study's leading trials, kept as results are written (the Pareto
-- front of the least-violating class and the top k of each objective;
-- study::ranking), so that the best trial and the front are read in the
-- size of those sets, and only leading trials keep their plot data.
-- `ranked` is 1 for studies created with it; older studies keep every
-- trial's plot data and are ranked from their trials as before.
ALTER TABLE studies ADD COLUMN ranked BIGINT NOT NULL DEFAULT 0;
CREATE TABLE IF NOT EXISTS study_ranks (
    study_id   BIGINT NOT NULL REFERENCES studies(id),
    number     BIGINT NOT NULL,
    violation  DOUBLE PRECISION NOT NULL,  -- total constraint violation, 0 when feasible
    objectives BYTEA NOT NULL,             -- each objective minimised, f64 little-endian
    front      BIGINT NOT NULL,            -- 1 on the front
    leads      BIGINT NOT NULL,            -- bit j: among the top k of objective j
    PRIMARY KEY (study_id, number)
);
