-- Each trial's values of its study's first two objectives as typed,
-- indexed columns (NULL until the trial is done, and for a failed trial
-- or a value that is not a finite number), so that a trials page sorted
-- by an objective reads its rows through an index instead of sorting
-- every trial's JSON. Filled here for trials stored before.
ALTER TABLE trials ADD COLUMN objective_0 DOUBLE PRECISION;
ALTER TABLE trials ADD COLUMN objective_1 DOUBLE PRECISION;
UPDATE trials t SET
    objective_0 = CAST(CAST(t.metrics AS jsonb) ->> (CAST(s.spec AS jsonb) -> 'objectives' -> 0 ->> 'metric') AS DOUBLE PRECISION),
    objective_1 = CAST(CAST(t.metrics AS jsonb) ->> (CAST(s.spec AS jsonb) -> 'objectives' -> 1 ->> 'metric') AS DOUBLE PRECISION)
FROM studies s
WHERE s.id = t.study_id AND t.metrics IS NOT NULL;
CREATE INDEX IF NOT EXISTS trials_objective_0 ON trials (study_id, objective_0, number);
CREATE INDEX IF NOT EXISTS trials_objective_1 ON trials (study_id, objective_1, number);
