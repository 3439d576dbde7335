-- elites run database, schema 1.
--
-- Conventions:
-- * u64 values are stored in INTEGER columns. Seeds are bit-cast to i64 (a seed above
--   i64::MAX reads back negative in the sqlite3 shell); every other u64 must fit in i64.
-- * Floating-point values use ANY columns constrained to typeof() = 'real': a REAL column would
--   store integral values as integers and turn -0.0 into 0, which breaks exact round trips.
-- * f32 vectors are BLOBs of little-endian f32 bytes.
-- * Times are milliseconds since the Unix epoch.

-- One row per run; carries everything a run listing needs without touching other tables.
CREATE TABLE runs (
    seq                 INTEGER PRIMARY KEY,            -- creation order
    run_id              TEXT    NOT NULL UNIQUE CHECK (length(run_id) > 0),
    state               TEXT    NOT NULL CHECK (state IN ('running', 'interrupted', 'finished')),
    config_toml         TEXT    NOT NULL,
    seed                INTEGER NOT NULL,               -- u64 bit-cast to i64
    generations_total   INTEGER NOT NULL CHECK (generations_total >= 0),
    spec_hash           TEXT    NOT NULL,
    created_at_ms       INTEGER NOT NULL,
    heartbeat_at_ms     INTEGER NOT NULL,
    last_generation     INTEGER CHECK (last_generation >= 0),  -- NULL before the first commit
    evaluations         INTEGER NOT NULL DEFAULT 0 CHECK (evaluations >= 0),
    archive_cells       INTEGER NOT NULL CHECK (archive_cells > 0),
    archive_dim         INTEGER NOT NULL CHECK (archive_dim > 0),
    archive_centroids   BLOB    NOT NULL CHECK (length(archive_centroids) = 4 * archive_cells * archive_dim),
    occupancy_dim       INTEGER CHECK (occupancy_dim > 0),
    occupancy_centroids BLOB CHECK (length(occupancy_centroids) % (4 * occupancy_dim) = 0),
    CHECK ((occupancy_dim IS NULL) = (occupancy_centroids IS NULL))
) STRICT;

-- One row per committed generation: metrics history and the checkpoint to resume from.
CREATE TABLE generations (
    run_id          TEXT    NOT NULL REFERENCES runs (run_id),
    generation      INTEGER NOT NULL CHECK (generation >= 0),
    filled          INTEGER NOT NULL CHECK (filled >= 0),
    coverage        ANY     NOT NULL CHECK (typeof(coverage) = 'real'),
    qd_score        ANY     NOT NULL CHECK (typeof(qd_score) = 'real'),
    max_fitness     ANY     CHECK (max_fitness IS NULL OR typeof(max_fitness) = 'real'),
    mean_fitness    ANY     CHECK (mean_fitness IS NULL OR typeof(mean_fitness) = 'real'),
    solved          INTEGER CHECK (solved IN (0, 1)),
    evaluations     INTEGER NOT NULL CHECK (evaluations >= 0),
    archive_digest  TEXT    NOT NULL,
    rng_state       BLOB    NOT NULL,
    committed_at_ms INTEGER NOT NULL,
    duration_ms     INTEGER NOT NULL,
    PRIMARY KEY (run_id, generation)
) STRICT;

-- The current archive: one row per filled cell, overwritten when the cell gets a new elite.
CREATE TABLE elites (
    run_id       TEXT    NOT NULL REFERENCES runs (run_id),
    cell         INTEGER NOT NULL CHECK (cell >= 0),
    fitness      ANY     NOT NULL CHECK (typeof(fitness) = 'real'),
    descriptor   BLOB    NOT NULL,
    genome       BLOB    NOT NULL,
    reached_goal INTEGER CHECK (reached_goal IN (0, 1)),
    generation   INTEGER NOT NULL CHECK (generation >= 0),
    PRIMARY KEY (run_id, cell)
) STRICT;
