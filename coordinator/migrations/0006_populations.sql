-- elites run database, schema 6: dominated-novelty populations (thesis Section 6.4.1).
--
-- A run whose archive is a dominated-novelty population has no tessellation: it stores
-- `archive_cells = 0`, no centroids and its number of places in `population` (NULL for a CVT
-- archive; the places are numbered like cells in `elites`), and no coverage (NULL), which is
-- not defined for a population. SQLite cannot relax a CHECK in
-- place, so `runs` and `generations` are rebuilt with every row kept as it was: each is copied
-- into a STRICT temporary table of ANY columns (values kept exactly, -0.0 and types included),
-- dropped, created anew and filled again. Foreign keys of the other tables are deferred to the
-- end of the transaction, when every row they refer to is back.
--
-- Conventions as in schema 1 (u64 in INTEGER, exact floats in ANY columns checked 'real').

PRAGMA defer_foreign_keys = ON;

CREATE TEMP TABLE runs_before_6 (
    seq ANY, run_id ANY, state ANY, config_toml ANY, seed ANY, generations_total ANY,
    spec_hash ANY, created_at_ms ANY, heartbeat_at_ms ANY, last_generation ANY,
    evaluations ANY, archive_cells ANY, archive_dim ANY, archive_centroids ANY,
    occupancy_dim ANY, occupancy_centroids ANY, owner ANY, projected_dim ANY,
    projected_centroids ANY
) STRICT;
INSERT INTO runs_before_6
    SELECT seq, run_id, state, config_toml, seed, generations_total, spec_hash, created_at_ms,
           heartbeat_at_ms, last_generation, evaluations, archive_cells, archive_dim,
           archive_centroids, occupancy_dim, occupancy_centroids, owner, projected_dim,
           projected_centroids
    FROM runs;

CREATE TEMP TABLE generations_before_6 (
    run_id ANY, generation ANY, filled ANY, coverage ANY, qd_score ANY, max_fitness ANY,
    mean_fitness ANY, solved ANY, evaluations ANY, archive_digest ANY, rng_state ANY,
    committed_at_ms ANY, duration_ms ANY, critic_loss ANY, mean_q ANY, greedy_fitness ANY,
    replay_size ANY, critic_steps ANY, policy_failures ANY, projected_coverage ANY,
    projected_qd_score ANY, accumulated_projected_coverage ANY,
    accumulated_projected_qd_score ANY
) STRICT;
INSERT INTO generations_before_6
    SELECT run_id, generation, filled, coverage, qd_score, max_fitness, mean_fitness, solved,
           evaluations, archive_digest, rng_state, committed_at_ms, duration_ms, critic_loss,
           mean_q, greedy_fitness, replay_size, critic_steps, policy_failures,
           projected_coverage, projected_qd_score, accumulated_projected_coverage,
           accumulated_projected_qd_score
    FROM generations;

DROP TABLE generations;
DROP TABLE runs;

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
    archive_cells       INTEGER NOT NULL CHECK (archive_cells >= 0),  -- 0: a population
    archive_dim         INTEGER NOT NULL CHECK (archive_dim > 0),
    archive_centroids   BLOB    NOT NULL CHECK (length(archive_centroids) = 4 * archive_cells * archive_dim),
    occupancy_dim       INTEGER CHECK (occupancy_dim > 0),
    occupancy_centroids BLOB CHECK (length(occupancy_centroids) % (4 * occupancy_dim) = 0),
    owner               TEXT CHECK (owner IS NULL OR length(owner) > 0),
    projected_dim       INTEGER CHECK (projected_dim > 0),
    projected_centroids BLOB
        CHECK (projected_centroids IS NULL OR length(projected_centroids) % (4 * projected_dim) = 0),
    population          INTEGER CHECK (population > 0),           -- NULL: a CVT archive
    CHECK ((population IS NULL) = (archive_cells > 0)),
    CHECK ((occupancy_dim IS NULL) = (occupancy_centroids IS NULL)),
    CHECK ((projected_dim IS NULL) = (projected_centroids IS NULL))
) STRICT;

CREATE TABLE generations (
    run_id          TEXT    NOT NULL REFERENCES runs (run_id),
    generation      INTEGER NOT NULL CHECK (generation >= 0),
    filled          INTEGER NOT NULL CHECK (filled >= 0),
    coverage        ANY     CHECK (coverage IS NULL OR typeof(coverage) = 'real'),  -- NULL: a population
    qd_score        ANY     NOT NULL CHECK (typeof(qd_score) = 'real'),
    max_fitness     ANY     CHECK (max_fitness IS NULL OR typeof(max_fitness) = 'real'),
    mean_fitness    ANY     CHECK (mean_fitness IS NULL OR typeof(mean_fitness) = 'real'),
    solved          INTEGER CHECK (solved IN (0, 1)),
    evaluations     INTEGER NOT NULL CHECK (evaluations >= 0),
    archive_digest  TEXT    NOT NULL,
    rng_state       BLOB    NOT NULL,
    committed_at_ms INTEGER NOT NULL,
    duration_ms     INTEGER NOT NULL,
    critic_loss     ANY     CHECK (critic_loss IS NULL OR typeof(critic_loss) = 'real'),
    mean_q          ANY     CHECK (mean_q IS NULL OR typeof(mean_q) = 'real'),
    greedy_fitness  ANY     CHECK (greedy_fitness IS NULL OR typeof(greedy_fitness) = 'real'),
    replay_size     INTEGER CHECK (replay_size >= 0),
    critic_steps    INTEGER CHECK (critic_steps >= 0),
    policy_failures INTEGER NOT NULL DEFAULT 0 CHECK (policy_failures >= 0),
    projected_coverage ANY
        CHECK (projected_coverage IS NULL OR typeof(projected_coverage) = 'real'),
    projected_qd_score ANY
        CHECK (projected_qd_score IS NULL OR typeof(projected_qd_score) = 'real'),
    accumulated_projected_coverage ANY
        CHECK (accumulated_projected_coverage IS NULL
            OR typeof(accumulated_projected_coverage) = 'real'),
    accumulated_projected_qd_score ANY
        CHECK (accumulated_projected_qd_score IS NULL
            OR typeof(accumulated_projected_qd_score) = 'real'),
    PRIMARY KEY (run_id, generation),
    CHECK ((critic_steps IS NULL) = (critic_loss IS NULL)
       AND (critic_steps IS NULL) = (mean_q IS NULL)
       AND (critic_steps IS NULL) = (replay_size IS NULL)
       AND (critic_steps IS NOT NULL OR greedy_fitness IS NULL)),
    CHECK ((accumulated_projected_qd_score IS NULL) = (projected_coverage IS NULL)
       AND (accumulated_projected_qd_score IS NULL) = (projected_qd_score IS NULL)
       AND (accumulated_projected_qd_score IS NULL) = (accumulated_projected_coverage IS NULL))
) STRICT;

INSERT INTO runs (seq, run_id, state, config_toml, seed, generations_total, spec_hash,
                  created_at_ms, heartbeat_at_ms, last_generation, evaluations, archive_cells,
                  archive_dim, archive_centroids, occupancy_dim, occupancy_centroids, owner,
                  projected_dim, projected_centroids)
    SELECT * FROM runs_before_6;
INSERT INTO generations SELECT * FROM generations_before_6;
DROP TABLE runs_before_6;
DROP TABLE generations_before_6;
