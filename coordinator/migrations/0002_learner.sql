-- elites run database, schema 2: the PGA-MAP-Elites learner.
--
-- A run with a gradient learner commits, with every generation, the learner's state (critics,
-- actor, optimiser states: one opaque versioned blob per run, overwritten) and the rows its
-- FIFO replay buffer gained (one chunk per generation). Chunks whose rows have all been
-- overwritten in the FIFO are deleted in the same transaction, so a run keeps a rolling window
-- of chunks covering the buffer. Runs without a learner have no rows here and NULL learner
-- figures in `generations`; databases of schema 1 stay valid unchanged.
--
-- Conventions as in schema 1 (u64 in INTEGER, exact floats in ANY columns checked 'real').

-- Learner figures of each generation, for status; all NULL when the run has no learner.
-- ADD COLUMN cannot add a table constraint, so the all-or-nothing rule sits on the last column
-- (SQLite column CHECKs may refer to other columns of the row). `greedy_fitness` may be NULL on
-- its own: the greedy actor is not evaluated every generation.
ALTER TABLE generations ADD COLUMN critic_loss ANY
    CHECK (critic_loss IS NULL OR typeof(critic_loss) = 'real');
ALTER TABLE generations ADD COLUMN mean_q ANY
    CHECK (mean_q IS NULL OR typeof(mean_q) = 'real');
ALTER TABLE generations ADD COLUMN greedy_fitness ANY
    CHECK (greedy_fitness IS NULL OR typeof(greedy_fitness) = 'real');
ALTER TABLE generations ADD COLUMN replay_size INTEGER
    CHECK (replay_size >= 0);
ALTER TABLE generations ADD COLUMN critic_steps INTEGER
    CHECK (critic_steps >= 0)
    CHECK ((critic_steps IS NULL) = (critic_loss IS NULL)
       AND (critic_steps IS NULL) = (mean_q IS NULL)
       AND (critic_steps IS NULL) = (replay_size IS NULL)
       AND (critic_steps IS NOT NULL OR greedy_fitness IS NULL));

-- The learner state after the run's latest learner commit: one row per run, upserted.
CREATE TABLE learner_state (
    run_id     TEXT    PRIMARY KEY REFERENCES runs (run_id),
    generation INTEGER NOT NULL CHECK (generation >= 0),  -- the generation that wrote it
    state      BLOB    NOT NULL,                          -- opaque, versioned by its producer
    FOREIGN KEY (run_id, generation) REFERENCES generations (run_id, generation)
) STRICT;

-- The rolling window of the run's replay buffer: the rows each generation appended.
-- Rows are numbered by the FIFO's total-insert counter; a chunk holds rows
-- [first_row, first_row + rows), and the chunks of a run are contiguous in that numbering.
CREATE TABLE replay_chunks (
    run_id     TEXT    NOT NULL REFERENCES runs (run_id),
    generation INTEGER NOT NULL CHECK (generation >= 0),  -- the generation that appended them
    first_row  INTEGER NOT NULL CHECK (first_row >= 0),
    rows       INTEGER NOT NULL CHECK (rows > 0),
    data       BLOB    NOT NULL CHECK (length(data) % (4 * rows) = 0 AND length(data) > 0),
    PRIMARY KEY (run_id, generation),
    FOREIGN KEY (run_id, generation) REFERENCES generations (run_id, generation)
) STRICT;

-- Reads and rolling deletes go by row number.
CREATE UNIQUE INDEX replay_chunks_by_row ON replay_chunks (run_id, first_row);
