//! Claims of runs: one process advances a run; stale, stopped and forced take-overs.

use super::*;

#[tokio::test]
async fn claims_refuse_a_live_run_and_force_takes_it_over() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let a = Store::open(&path).await.unwrap();
    a.create_run(&new_run("r1", 1)).await.unwrap();
    let b = Store::open_existing(&path).await.unwrap();
    assert_ne!(a.owner(), b.owner());
    assert_eq!(owner_of(&a, "r1").await.as_deref(), Some(a.owner()));

    // The heartbeat (1_000, from the creation) is 2.5 s old: the run is alive.
    let before = a.run_summary("r1").await.unwrap();
    let err = b.claim_run("r1", 3_500, STALE, false).await.unwrap_err();
    assert!(
        matches!(&err, StoreError::RunBusy { run, heartbeat_age_ms: 2_500, .. } if run == "r1"),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(message.contains("`r1`"), "{message}");
    assert!(message.contains("2.5 s old"), "{message}");
    assert_eq!(a.run_summary("r1").await.unwrap(), before);
    assert_eq!(owner_of(&a, "r1").await.as_deref(), Some(a.owner()));

    // The owner may claim its own run again; --force takes it over.
    a.claim_run("r1", 3_600, STALE, false).await.unwrap();
    b.claim_run("r1", 4_000, STALE, true).await.unwrap();
    assert_eq!(owner_of(&a, "r1").await.as_deref(), Some(b.owner()));
    let taken = b.load_run("r1").await.unwrap();
    assert_eq!(
        (taken.summary.state, taken.summary.heartbeat_at_ms),
        (RunState::Running, 4_000)
    );

    // The previous owner's writes are refused and change nothing.
    let errors = vec![
        a.commit_generation("r1", &generation(0), &[elite(0, 1.0, 0)], None)
            .await
            .unwrap_err(),
        a.heartbeat("r1", 5_000).await.unwrap_err(),
        a.set_state("r1", RunState::Interrupted, 5_000)
            .await
            .unwrap_err(),
        a.set_state("r1", RunState::Finished, 5_000)
            .await
            .unwrap_err(),
    ];
    for err in errors {
        assert!(
            matches!(&err, StoreError::ClaimLost { run, .. } if run == "r1"),
            "{err:?}"
        );
        assert!(err.to_string().contains("another process"), "{err}");
    }
    assert_eq!(b.load_run("r1").await.unwrap(), taken);
    assert!(b.generations("r1").await.unwrap().is_empty());
    assert_eq!(owner_of(&a, "r1").await.as_deref(), Some(b.owner()));

    // The new owner goes on.
    b.commit_generation("r1", &generation(0), &[elite(0, 1.0, 0)], None)
        .await
        .unwrap();
    b.heartbeat("r1", 6_000).await.unwrap();
    let summary = b.run_summary("r1").await.unwrap();
    assert_eq!(
        (summary.last_generation, summary.heartbeat_at_ms),
        (Some(0), 6_000)
    );
}

#[tokio::test]
async fn stale_and_stopped_runs_are_claimed_without_force() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let a = Store::open(&path).await.unwrap();
    let b = Store::open_existing(&path).await.unwrap();

    // A process that died: its run stays `running` with a stale heartbeat.
    a.create_run(&new_run("dead", 1)).await.unwrap();
    b.claim_run("dead", 1_000 + STALE, STALE, false)
        .await
        .unwrap();
    assert_eq!(owner_of(&b, "dead").await.as_deref(), Some(b.owner()));

    // A clean stop releases the claim: the run is free at once.
    a.create_run(&new_run("stopped", 2)).await.unwrap();
    a.set_state("stopped", RunState::Interrupted, 2_000)
        .await
        .unwrap();
    assert_eq!(owner_of(&a, "stopped").await, None);
    b.claim_run("stopped", 2_001, STALE, false).await.unwrap();
    let summary = b.run_summary("stopped").await.unwrap();
    assert_eq!(
        (summary.state, summary.heartbeat_at_ms),
        (RunState::Running, 2_001)
    );

    // A finished run has nothing to claim, forced or not; an unknown one is named.
    a.create_run(&new_run("done", 3)).await.unwrap();
    a.set_state("done", RunState::Finished, 3_000)
        .await
        .unwrap();
    assert_eq!(owner_of(&a, "done").await, None);
    for force in [false, true] {
        let err = b.claim_run("done", 3_001, STALE, force).await.unwrap_err();
        assert!(
            matches!(&err, StoreError::RunFinished { run, .. } if run == "done"),
            "{err:?}"
        );
    }
    assert_eq!(
        b.run_summary("done").await.unwrap().state,
        RunState::Finished
    );
    let err = b.claim_run("nope", 0, STALE, true).await.unwrap_err();
    assert!(matches!(err, StoreError::UnknownRun { .. }), "{err:?}");
}

#[tokio::test]
async fn running_run_without_owner_counts_as_alive() {
    // A run advanced by a build before claims: `running`, no owner.
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let old = Store::open(&path).await.unwrap();
    old.create_run(&new_run("r1", 1)).await.unwrap();
    sqlx::query("UPDATE runs SET owner = NULL WHERE run_id = 'r1'")
        .execute(&old.pool)
        .await
        .unwrap();
    let store = Store::open_existing(&path).await.unwrap();
    let err = store
        .claim_run("r1", 1_500, STALE, false)
        .await
        .unwrap_err();
    assert!(
        matches!(
            err,
            StoreError::RunBusy {
                heartbeat_age_ms: 500,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(owner_of(&store, "r1").await, None);
    store
        .claim_run("r1", 1_000 + STALE, STALE, false)
        .await
        .unwrap();
    assert_eq!(owner_of(&store, "r1").await.as_deref(), Some(store.owner()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_claims_let_one_win() {
    const CLAIMERS: usize = 4;
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let creator = Store::open(&path).await.unwrap();
    creator.create_run(&new_run("r1", 1)).await.unwrap();
    creator
        .set_state("r1", RunState::Interrupted, 1_000)
        .await
        .unwrap();
    let mut stores = Vec::new();
    for _ in 0..CLAIMERS {
        stores.push(Store::open_existing(&path).await.unwrap());
    }
    for attempt in 0..10 {
        let now = 2_000 + attempt;
        let claims: Vec<_> = stores
            .iter()
            .map(|store| {
                let store = store.clone();
                tokio::spawn(async move { store.claim_run("r1", now, STALE, false).await })
            })
            .collect();
        let mut winners = Vec::new();
        for (i, claim) in claims.into_iter().enumerate() {
            match claim.await.unwrap() {
                Ok(()) => winners.push(i),
                Err(StoreError::RunBusy { .. }) => {}
                Err(e) => panic!("try {attempt}: {e:?}"),
            }
        }
        assert_eq!(winners.len(), 1, "try {attempt}: winners {winners:?}");
        let winner = &stores[winners[0]];
        assert_eq!(
            owner_of(winner, "r1").await.as_deref(),
            Some(winner.owner())
        );
        winner
            .set_state("r1", RunState::Interrupted, now)
            .await
            .unwrap();
    }
}
