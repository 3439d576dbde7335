-- elites run database, schema 4: projected metrics (thesis Definition 27).
--
-- Every archive is also projected onto a reference space Φ′ of its environment (the final
-- position, or the feet-contact proportions), tessellated once per run. Runs created before
-- schema 4, and runs of environments without a reference space, have NULL reference
-- centroids, NULL projected figures and no accumulated cells; they resume without projected
-- metrics.
--
-- Conventions as in schema 1 (u64 in INTEGER, exact floats in ANY columns checked 'real').

-- The reference tessellation of Φ′, fixed at creation like the archive's centroids.
ALTER TABLE runs ADD COLUMN projected_dim INTEGER CHECK (projected_dim > 0);
ALTER TABLE runs ADD COLUMN projected_centroids BLOB
    CHECK (projected_centroids IS NULL OR length(projected_centroids) % (4 * projected_dim) = 0)
    CHECK ((projected_dim IS NULL) = (projected_centroids IS NULL));

-- Projected coverage and QD score over the current elites, and accumulated over every policy
-- inserted so far; all four NULL or none.
ALTER TABLE generations ADD COLUMN projected_coverage ANY
    CHECK (projected_coverage IS NULL OR typeof(projected_coverage) = 'real');
ALTER TABLE generations ADD COLUMN projected_qd_score ANY
    CHECK (projected_qd_score IS NULL OR typeof(projected_qd_score) = 'real');
ALTER TABLE generations ADD COLUMN accumulated_projected_coverage ANY
    CHECK (accumulated_projected_coverage IS NULL
        OR typeof(accumulated_projected_coverage) = 'real');
ALTER TABLE generations ADD COLUMN accumulated_projected_qd_score ANY
    CHECK (accumulated_projected_qd_score IS NULL
        OR typeof(accumulated_projected_qd_score) = 'real')
    CHECK ((accumulated_projected_qd_score IS NULL) = (projected_coverage IS NULL)
       AND (accumulated_projected_qd_score IS NULL) = (projected_qd_score IS NULL)
       AND (accumulated_projected_qd_score IS NULL) = (accumulated_projected_coverage IS NULL));

-- The reference descriptor φ′ of each elite (little-endian f32), to project the archive again
-- on resume; NULL for elites stored before schema 4 and without a reference space.
ALTER TABLE elites ADD COLUMN projected BLOB CHECK (projected IS NULL OR length(projected) % 4 = 0);

-- The accumulated projected repertoire: the best fitness of every policy inserted into the run
-- so far, per reference cell; one row per filled reference cell, upserted by the generation
-- that raised it, in that generation's transaction. Only rises.
CREATE TABLE accumulated_projected (
    run_id     TEXT    NOT NULL REFERENCES runs (run_id),
    cell       INTEGER NOT NULL CHECK (cell >= 0),
    fitness    ANY     NOT NULL CHECK (typeof(fitness) = 'real'),
    generation INTEGER NOT NULL CHECK (generation >= 0),  -- the generation that set it
    PRIMARY KEY (run_id, cell),
    FOREIGN KEY (run_id, generation) REFERENCES generations (run_id, generation)
) STRICT;
