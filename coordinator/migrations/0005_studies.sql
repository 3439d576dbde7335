-- elites run database, schema 5: studies, grids of ordinary runs.
--
-- Conventions as in schema 1.

-- One row per study: the plan as given and the command line's overrides, for the record; the
-- runs themselves are planned in study_runs.
CREATE TABLE studies (
    seq           INTEGER PRIMARY KEY,                 -- creation order
    study_id      TEXT    NOT NULL UNIQUE CHECK (length(study_id) > 0),
    name          TEXT    NOT NULL,
    plan_toml     TEXT    NOT NULL,
    plan_path     TEXT    NOT NULL,
    cli_sets      TEXT    NOT NULL,                    -- JSON array of the --set arguments
    created_at_ms INTEGER NOT NULL
) STRICT;

-- One row per planned run of a study, in run order. `config_toml` is the run's resolved
-- configuration; `run_id` is NULL until the run is created (runs are created when their turn
-- comes, since creating one computes its tessellations).
CREATE TABLE study_runs (
    study_id    TEXT    NOT NULL REFERENCES studies (study_id),
    position    INTEGER NOT NULL CHECK (position >= 0),
    labels      TEXT    NOT NULL,                      -- JSON array of [axis, label], axis order
    seed        INTEGER NOT NULL,                      -- u64 bit-cast to i64
    config_toml TEXT    NOT NULL,
    run_id      TEXT    UNIQUE REFERENCES runs (run_id),
    PRIMARY KEY (study_id, position)
) STRICT;
