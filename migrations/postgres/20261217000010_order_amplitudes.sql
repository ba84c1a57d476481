-- Each trial's order amplitudes (study::order_amplitudes: per signal each
-- order's kind, number and amplitude as an f32, about 7 bytes an order),
-- kept for every trial whatever keeps its plot data, so that a study's
-- order amplitudes read across its trials without recomputing any. NULL
-- for trials stored before and for trials without orders.
ALTER TABLE trials ADD COLUMN order_amplitudes BYTEA;
