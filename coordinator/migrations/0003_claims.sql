-- elites run database, schema 3: exclusive claims of runs; policy failures.
--
-- Conventions as in schema 1 (u64 in INTEGER, exact floats in ANY columns checked 'real').

-- The process that advances the run: a random token per process, NULL when no process owns
-- the run (it was stopped cleanly, or last run by a build before schema 3). A process sets it
-- when it creates the run, or claims the run in one BEGIN IMMEDIATE transaction (refused while
-- another owner's heartbeat is fresh, unless forced); every later write of that process
-- (commit, heartbeat, state change) checks it in the same transaction, so a process whose run
-- was taken over writes nothing more. A clean stop sets it back to NULL. A `running` run with
-- a NULL owner and a fresh heartbeat belongs to a process of an older build: it counts as
-- alive.
ALTER TABLE runs ADD COLUMN owner TEXT CHECK (owner IS NULL OR length(owner) > 0);

-- Offspring of the run so far whose evaluation failed because of the policy (non-finite or
-- out-of-range results); they are not inserted. 0 for generations committed before schema 3.
ALTER TABLE generations ADD COLUMN policy_failures INTEGER NOT NULL DEFAULT 0
    CHECK (policy_failures >= 0);
