-- Each trial's values of its study's first two objectives as typed,
-- indexed columns (NULL until the trial is done, and for a failed trial
-- or a value that is not a finite number), so that a trials page sorted
-- by an objective reads its rows through an index instead of sorting
-- every trial's JSON. Filled here for trials stored before.
ALTER TABLE trials ADD COLUMN objective_0 REAL;
ALTER TABLE trials ADD COLUMN objective_1 REAL;
UPDATE trials SET
    objective_0 = json_extract(metrics, '$.' || (SELECT json_extract(s.spec, '$.objectives[0].metric') FROM studies s WHERE s.id = trials.study_id)),
    objective_1 = json_extract(metrics, '$.' || (SELECT json_extract(s.spec, '$.objectives[1].metric') FROM studies s WHERE s.id = trials.study_id))
WHERE metrics IS NOT NULL;
CREATE INDEX IF NOT EXISTS trials_objective_0 ON trials (study_id, objective_0, number);
CREATE INDEX IF NOT EXISTS trials_objective_1 ON trials (study_id, objective_1, number);
