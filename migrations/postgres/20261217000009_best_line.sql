-- Whether a study's ranking holds the steps of its best-so-far line
-- (study::ranking::STEP, bit 63 of study_ranks.leads), so that a plot of
-- the line reads its steps instead of every trial: 1 for studies created
-- with it. Older studies' lines are drawn from their trials as before.
ALTER TABLE studies ADD COLUMN best_line BIGINT NOT NULL DEFAULT 0;
