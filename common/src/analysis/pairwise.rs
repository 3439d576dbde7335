//! Distance matrices of a population's samples (thesis Section 4.2): every pair under one
//! behavioural metric, in parallel; the policy-level metric of Theorem 9 with matched
//! seeds; and the average distances of Tables 4.2–4.4.

use super::AnalysisError;
use super::behaviour::{BehaviourMetric, DistanceWorkspace, OccupancySpace, Sample, distance};
use super::matrix::DistanceMatrix;
use rayon::prelude::*;

/// Where a sample comes from: sample `index` of policy `policy` aggregates episodes
/// `index · a … index · a + a − 1` of that policy, which every policy played from the same
/// reset seeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleOrigin {
    /// The policy.
    pub policy: usize,
    /// The sample's position among the policy's samples (its seeds).
    pub index: usize,
}

/// The `n × n` matrix of `metric` between all `samples`, each pair computed once (rows
/// in parallel, one workspace per task) and mirrored; the diagonal is zero. The result
/// does not depend on the number of threads.
pub fn pairwise(
    metric: BehaviourMetric,
    samples: &[Sample],
    occupancy: Option<&OccupancySpace>,
) -> Result<DistanceMatrix, AnalysisError> {
    let n = samples.len();
    let rows: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map_init(DistanceWorkspace::default, |workspace, i| {
            (i + 1..n)
                .map(|j| {
                    distance(metric, &samples[i], &samples[j], occupancy, workspace)
                        .map_err(|e| AnalysisError::Distance(format!("samples {i} and {j}: {e}")))
                })
                .collect::<Result<Vec<f64>, AnalysisError>>()
        })
        .collect::<Result<_, _>>()?;
    let mut data = vec![0.0; n * n];
    for (i, row) in rows.iter().enumerate() {
        for (offset, &d) in row.iter().enumerate() {
            let j = i + 1 + offset;
            data[i * n + j] = d;
            data[j * n + i] = d;
        }
    }
    DistanceMatrix::new(n, data)
}

/// The policy-level metric of Theorem 9 (eq. 4.18) from a sample-level matrix:
/// `d_Π(π, π̃) ≈ mean over i of d(π_i, π̃_i)`, the mean distance of the samples played
/// from the same seeds. Every policy `0 .. policies` needs the same sample indices.
pub fn matched(
    samples: &DistanceMatrix,
    origins: &[SampleOrigin],
    policies: usize,
) -> Result<DistanceMatrix, AnalysisError> {
    if origins.len() != samples.len() {
        return Err(AnalysisError::Parameter {
            name: "origins",
            problem: format!(
                "{} sample origins for a {0}-sample matrix of {} samples",
                origins.len(),
                samples.len()
            ),
        });
    }
    // by_policy[p][index] = the sample's position in the matrix.
    let mut by_policy: Vec<Vec<Option<usize>>> = vec![Vec::new(); policies];
    for (s, o) in origins.iter().enumerate() {
        let Some(row) = by_policy.get_mut(o.policy) else {
            return Err(AnalysisError::IndexOutOfRange {
                what: "policy of a sample",
                index: o.policy,
                len: policies,
            });
        };
        if row.len() <= o.index {
            row.resize(o.index + 1, None);
        }
        row[o.index] = Some(s);
    }
    let count = by_policy.first().map_or(0, Vec::len);
    for (p, row) in by_policy.iter().enumerate() {
        if row.len() != count || row.iter().any(Option::is_none) || count == 0 {
            return Err(AnalysisError::Parameter {
                name: "samples",
                problem: format!(
                    "matched seeds need the same samples of every policy: policy {p} has \
                     {} of the {count} of policy 0",
                    row.iter().flatten().count()
                ),
            });
        }
    }
    let index = |p: usize, i: usize| by_policy[p][i].unwrap_or(0);
    let mut data = vec![0.0; policies * policies];
    for p in 0..policies {
        for q in p + 1..policies {
            let d = (0..count)
                .map(|i| samples.get(index(p, i), index(q, i)))
                .sum::<f64>()
                / count as f64;
            data[p * policies + q] = d;
            data[q * policies + p] = d;
        }
    }
    DistanceMatrix::new(policies, data)
}

/// Mean and (population) standard deviation of a set of distances.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (divided by the count).
    pub std: f64,
    /// Number of pairs.
    pub pairs: usize,
}

impl MeanStd {
    fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        Some(Self {
            mean,
            std: var.sqrt(),
            pairs: values.len(),
        })
    }
}

/// The average distances of Tables 4.2–4.4 over the pairs of distinct samples; `None`
/// where no pair is of the kind.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AverageDistances {
    /// Samples of the same policy from different seeds (Table 4.2).
    pub same_policy_different_seeds: Option<MeanStd>,
    /// Samples of different policies from the same seeds (Table 4.3).
    pub different_policies_same_seeds: Option<MeanStd>,
    /// Samples of different policies from different seeds (Table 4.4).
    pub different_policies_different_seeds: Option<MeanStd>,
}

/// [`AverageDistances`] of a sample-level matrix.
pub fn average_distances(
    samples: &DistanceMatrix,
    origins: &[SampleOrigin],
) -> Result<AverageDistances, AnalysisError> {
    if origins.len() != samples.len() {
        return Err(AnalysisError::Parameter {
            name: "origins",
            problem: format!(
                "{} sample origins for a matrix of {} samples",
                origins.len(),
                samples.len()
            ),
        });
    }
    let (mut same_policy, mut same_seeds, mut neither) = (Vec::new(), Vec::new(), Vec::new());
    for (i, a) in origins.iter().enumerate() {
        for (j, b) in origins.iter().enumerate().skip(i + 1) {
            let d = samples.get(i, j);
            match (a.policy == b.policy, a.index == b.index) {
                (true, false) => same_policy.push(d),
                (false, true) => same_seeds.push(d),
                (false, false) => neither.push(d),
                (true, true) => {}
            }
        }
    }
    Ok(AverageDistances {
        same_policy_different_seeds: MeanStd::of(&same_policy),
        different_policies_same_seeds: MeanStd::of(&same_seeds),
        different_policies_different_seeds: MeanStd::of(&neither),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::behaviour::sample;
    use crate::rollout::Episode;

    fn episode(len: usize, shift: f32) -> Episode {
        let mut e = Episode {
            obs_dim: 1,
            action_dim: 1,
            ..Episode::default()
        };
        for t in 0..len {
            let x = (t as f32 * 0.3 + shift).sin();
            e.observations.push(x);
            e.actions.push(x * shift);
            e.rewards.push(1.0);
            e.dones.push(false);
        }
        e.final_observation = vec![shift];
        e
    }

    /// 3 policies x 2 samples, sample `i` of every policy from the same "seed".
    fn population(metric: BehaviourMetric) -> (Vec<Sample>, Vec<SampleOrigin>) {
        let mut samples = Vec::new();
        let mut origins = Vec::new();
        for policy in 0..3 {
            for index in 0..2 {
                let e = episode(10 + 3 * index, policy as f32 + 0.1 * index as f32);
                samples.push(sample(metric, &[&e], None).unwrap());
                origins.push(SampleOrigin { policy, index });
            }
        }
        (samples, origins)
    }

    #[test]
    fn matrices_are_symmetric_and_independent_of_the_thread_count() {
        for metric in [
            BehaviourMetric::Ot,
            BehaviourMetric::Dtw,
            BehaviourMetric::Signature(2),
        ] {
            let (samples, _) = population(metric);
            let run = |threads| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| pairwise(metric, &samples, None))
                    .unwrap()
            };
            let one = run(1);
            assert_eq!(one, run(2));
            for i in 0..6 {
                assert_eq!(one.get(i, i), 0.0);
                for j in 0..6 {
                    assert_eq!(one.get(i, j).to_bits(), one.get(j, i).to_bits());
                }
            }
        }
    }

    #[test]
    fn matched_seeds_average_the_same_seed_pairs() {
        let (samples, origins) = population(BehaviourMetric::Last);
        let d = pairwise(BehaviourMetric::Last, &samples, None).unwrap();
        let m = matched(&d, &origins, 3).unwrap();
        // Policy p's samples sit at rows 2p and 2p + 1.
        let want = (d.get(0, 4) + d.get(1, 5)) / 2.0;
        assert_eq!(m.get(0, 2), want);
        assert_eq!(m.get(2, 0), want);
        let avg = average_distances(&d, &origins).unwrap();
        let same = avg.same_policy_different_seeds.unwrap();
        assert_eq!(same.pairs, 3);
        assert_eq!(same.mean, (d.get(0, 1) + d.get(2, 3) + d.get(4, 5)) / 3.0);
        assert_eq!(avg.different_policies_same_seeds.unwrap().pairs, 6);
        assert_eq!(avg.different_policies_different_seeds.unwrap().pairs, 6);
        // A policy without all samples cannot be matched.
        let e = matched(&d.select(&[0, 1, 2, 3, 4]).unwrap(), &origins[..5], 3).unwrap_err();
        assert!(e.to_string().contains("policy 2"), "{e}");
    }
}
