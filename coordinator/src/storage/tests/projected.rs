//! Projected metrics in the store (schema 4).

use super::*;

/// Schema 4: the reference tessellation, each elite's φ′, the projected figures of every
/// generation and the accumulated repertoire (upserted cell by cell) round-trip bit for bit;
/// runs without them read back `None` and nothing.
#[tokio::test]
async fn projected_metrics_round_trip() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    let reference = Blob2d {
        dim: 2,
        data: vec![-0.5, -0.0, 0.5, 0.25, f32::MIN_POSITIVE, 1.0],
    };
    store
        .create_run(&NewRun {
            projected_centroids: Some(reference.clone()),
            ..new_run("p", 3)
        })
        .await
        .unwrap();
    store.create_run(&new_run("plain", 4)).await.unwrap();
    let record = |g: u64, raised: Vec<ProjectedCell>| GenerationRecord {
        projected: Some(ProjectedRecord {
            coverage: 100.0 / 3.0 * (g + 1) as f64,
            qd_score: -0.0,
            accumulated_coverage: 100.0,
            accumulated_qd_score: 1e-300 + g as f64,
            raised,
        }),
        ..generation(g)
    };
    let cells = |v: &[(u32, f32)]| {
        v.iter()
            .map(|&(cell, fitness)| ProjectedCell { cell, fitness })
            .collect::<Vec<_>>()
    };
    let e0 = EliteRecord {
        projected: Some(vec![0.25, -0.0]),
        ..elite(0, -1.5, 0)
    };
    let e1 = EliteRecord {
        projected: Some(vec![f32::from_bits(1), 0.75]),
        ..elite(1, -0.0, 0)
    };
    store
        .commit_generation(
            "p",
            &record(0, cells(&[(0, -1.5), (2, -0.0)])),
            &[e0, e1],
            None,
        )
        .await
        .unwrap();
    store
        .commit_generation("p", &record(1, cells(&[(2, 3.25)])), &[], None)
        .await
        .unwrap();
    store
        .commit_generation("p", &record(2, Vec::new()), &[], None)
        .await
        .unwrap();

    let run = store.load_run("p").await.unwrap();
    assert_eq!(run.projected_centroids.as_ref().unwrap().dim, 2);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&run.projected_centroids.unwrap().data),
        bits(&reference.data)
    );
    let accumulated: Vec<(u32, u32)> = run
        .accumulated_projected
        .iter()
        .map(|c| (c.cell, c.fitness.to_bits()))
        .collect();
    assert_eq!(
        accumulated,
        vec![(0, (-1.5f32).to_bits()), (2, 3.25f32.to_bits())]
    );
    let projected: Vec<Vec<u32>> = run
        .elites
        .iter()
        .map(|e| bits(e.projected.as_deref().unwrap()))
        .collect();
    assert_eq!(
        projected,
        vec![bits(&[0.25, -0.0]), bits(&[f32::from_bits(1), 0.75])]
    );
    let history = store.generations("p").await.unwrap();
    for (g, read) in history.iter().enumerate() {
        let want = record(g as u64, Vec::new());
        assert_eq!(read.projected, want.projected);
        let p = read.projected.as_ref().unwrap();
        assert_eq!(p.qd_score.to_bits(), (-0.0f64).to_bits());
    }
    assert_eq!(
        run.summary.latest.unwrap().projected,
        record(2, Vec::new()).projected
    );

    // A run without a reference space.
    store
        .commit_generation("plain", &generation(0), &[elite(1, 2.0, 0)], None)
        .await
        .unwrap();
    let plain = store.load_run("plain").await.unwrap();
    assert_eq!(plain.projected_centroids, None);
    assert!(plain.accumulated_projected.is_empty());
    assert_eq!(plain.elites[0].projected, None);
    assert_eq!(plain.summary.latest.unwrap().projected, None);

    // NaN and a cell raised twice are refused before anything is written.
    let mut nan = record(3, Vec::new());
    nan.projected.as_mut().unwrap().accumulated_qd_score = f64::NAN;
    assert!(matches!(
        store.commit_generation("p", &nan, &[], None).await,
        Err(StoreError::Invalid { .. })
    ));
    let twice = record(3, cells(&[(1, 0.0), (1, 1.0)]));
    assert!(matches!(
        store.commit_generation("p", &twice, &[], None).await,
        Err(StoreError::Invalid { .. })
    ));
    assert_eq!(store.generations("p").await.unwrap().len(), 3);
    store.close().await;
}
