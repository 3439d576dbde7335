//! Tests of the report: tables and CSV on hand-made runs, the pairing against
//! `mann_whitney_u`, the SVGs, the thesis data, and a report of a study in a temporary
//! SQLite store read back from its files.

use elites_common::stats::mann_whitney_u;

use super::csv::{Csv, parse};
use super::*;
use crate::storage::GenerationRecord;

fn record(generation: u64, fitness: f64, coverage: f64) -> GenerationRecord {
    GenerationRecord {
        generation,
        filled: generation + 1,
        coverage: Some(coverage),
        qd_score: 10.0 * coverage,
        max_fitness: Some(fitness),
        mean_fitness: Some(fitness - 1.0),
        solved: Some(fitness > -10.0),
        evaluations: 32 * (generation + 1),
        archive_digest: format!("d{generation}"),
        rng_state: vec![],
        committed_at_ms: 1_000 + generation as i64,
        duration_ms: 1_500 + 10 * generation as i64,
        policy_failures: 0,
        learner: None,
        projected: Some(crate::storage::ProjectedRecord {
            coverage: coverage / 2.0,
            qd_score: 5.0 * coverage,
            accumulated_coverage: coverage,
            accumulated_qd_score: 10.0 * coverage,
            raised: Vec::new(),
        }),
    }
}

/// A run of `generations` generations whose max fitness climbs from `start` by `step`.
fn run(
    position: u64,
    labels: &[(&str, &str)],
    seed: u64,
    generations: u64,
    start: f64,
    step: f64,
) -> RunData {
    RunData {
        position,
        labels: labels
            .iter()
            .map(|(a, l)| ((*a).to_owned(), (*l).to_owned()))
            .collect(),
        seed,
        run_id: format!("run-{position}"),
        env_name: "point_maze".to_owned(),
        finished: true,
        generations: (0..generations)
            .map(|g| {
                record(
                    g,
                    start + step * g as f64,
                    0.1 * (g + 1) as f64 + 0.01 * seed as f64,
                )
            })
            .collect(),
    }
}

const A: &str = "Occupancy Sinkhorn";
const B: &str = "Random BD";
const C: &str = "Odd, \"quoted\" label";

/// Three descriptors x four seeds, four generations each.
fn study() -> StudyData {
    let mut runs = Vec::new();
    for (d, label) in [A, B, C].into_iter().enumerate() {
        for seed in 0..4 {
            let position = runs.len() as u64;
            let start = -100.0 + 7.0 * d as f64 + 3.0 * ((seed * 5 + d as u64) % 4) as f64;
            runs.push(run(
                position,
                &[("descriptor", label)],
                seed,
                4,
                start,
                1.0 + d as f64,
            ));
        }
    }
    StudyData {
        info: StudyInfo {
            study_id: "s1".to_owned(),
            name: "tiny".to_owned(),
            planned_runs: runs.len(),
        },
        runs,
        not_started: 0,
        left_out_unfinished: 0,
    }
}

/// A study holding some of a plan's runs, merged with the report of all of them, reports
/// as the whole plan does; bad files are refused naming the line.
#[test]
fn merged_reports_equal_the_whole_study_s_report() {
    let whole = study();
    let full = build_report(&whole, &ReportOptions::default()).unwrap();
    let mut piece = whole.clone();
    piece.runs.retain(|r| r.position % 3 == 1);
    piece.info.planned_runs = piece.runs.len();
    let source = std::path::Path::new("earlier/generations.csv");
    let added = merge::merge_previous(&mut piece, &full.generations_csv, source).unwrap();
    assert_eq!(added, whole.runs.len() - 4);
    assert_eq!(piece.runs.len(), whole.runs.len());
    assert_eq!(piece.info.planned_runs, whole.runs.len());
    let merged = build_report(&piece, &ReportOptions::default()).unwrap();
    assert_eq!(merged.generations_csv, full.generations_csv);
    assert_eq!(merged.final_csv, full.final_csv);
    assert_eq!(merged.tests, full.tests);
    // The study's own runs win over the file's: nothing is added twice.
    let again = merge::merge_previous(&mut piece, &full.generations_csv, source).unwrap();
    assert_eq!(again, 0);

    let header_only = full.generations_csv.lines().next().unwrap().to_owned();
    // The last row belongs to a run the pieces below do not have.
    let last = full.generations_csv.rfind(",true\r\n").unwrap();
    let not_a_flag = format!(
        "{},yes\r\n{}",
        &full.generations_csv[..last],
        &full.generations_csv[last + ",true\r\n".len()..]
    );
    for (text, says) in [
        (String::new(), "line 1: the file is empty"),
        (
            full.generations_csv.replacen("descriptor", "bd", 1),
            "line 1: the columns are",
        ),
        (format!("{header_only}\r\nx,1\r\n"), "line 2: 2 fields"),
        (not_a_flag, "finished \"yes\""),
    ] {
        let mut piece = whole.clone();
        piece.runs.truncate(1);
        let err = merge::merge_previous(&mut piece, &text, source).unwrap_err();
        let message = err.to_string();
        assert!(message.contains("earlier/generations.csv"), "{message}");
        assert!(message.contains(says), "{says}: {message}");
    }
}

#[test]
fn unfinished_runs_can_be_left_out() {
    let mut data = study();
    data.runs[1].finished = false;
    data.runs[5].finished = false;
    assert_eq!(data.unfinished(), 2);
    assert_eq!(data.keep_finished(), 2);
    assert_eq!((data.runs.len(), data.unfinished()), (10, 0));
    let report = build_report(&data, &ReportOptions::default()).unwrap();
    assert!(
        report.summary_lines()[1].contains("2 unfinished left out"),
        "{:?}",
        report.summary_lines()
    );
}

#[test]
fn csv_quotes_commas_quotes_newlines_and_edge_spaces() {
    let mut csv = Csv::new(&["a", "b,c"]);
    csv.row(&["plain", "with \"quote\""]);
    csv.row(&["line\nbreak", " padded"]);
    csv.row(&["", "x"]);
    let text = csv.finish();
    assert_eq!(
        text,
        "a,\"b,c\"\r\nplain,\"with \"\"quote\"\"\"\r\n\"line\nbreak\",\" padded\"\r\n,x\r\n"
    );
    let rows = parse(&text).unwrap();
    assert_eq!(
        rows,
        vec![
            vec!["a", "b,c"],
            vec!["plain", "with \"quote\""],
            vec!["line\nbreak", " padded"],
            vec!["", "x"],
        ]
    );
    assert!(parse("a,\"open\r\n").is_err());
    assert!(parse("a,b\"c\r\n").is_err());
}

#[test]
fn metrics_parse_by_name_and_unknown_names_list_the_choices() {
    for m in Metric::ALL {
        assert_eq!(Metric::parse(m.name()).unwrap(), m);
    }
    let err = Metric::parse("fitness").unwrap_err();
    let text = err.to_string();
    assert!(text.contains("\"fitness\"") && text.contains("max_fitness, mean_fitness, solved"));
    let r = record(0, -3.0, 0.5);
    assert_eq!(Metric::Solved.value(&r), Some(1.0));
    assert_eq!(Metric::QdScore.value(&r), Some(5.0));
}

#[test]
fn generation_and_final_csvs_have_a_row_per_run_and_generation() {
    let data = study();
    let report = build_report(&data, &ReportOptions::default()).unwrap();
    let rows = parse(&report.generations_csv).unwrap();
    assert_eq!(
        rows[0],
        vec![
            "descriptor",
            "seed",
            "run_id",
            "generation",
            "coverage",
            "qd_score",
            "max_fitness",
            "mean_fitness",
            "solved",
            "projected_coverage",
            "projected_qd_score",
            "accumulated_projected_coverage",
            "accumulated_projected_qd_score",
            "evaluations",
            "seconds",
            "position",
            "environment",
            "finished"
        ]
    );
    assert_eq!(rows.len(), 1 + 12 * 4);
    // The odd label reads back whole; values read back exactly.
    let odd = rows.iter().find(|r| r[0] == C).unwrap();
    let run = data.runs.iter().find(|r| r.run_id == odd[2]).unwrap();
    let g: u64 = odd[3].parse().unwrap();
    let want = run.at(g).unwrap();
    assert_eq!(odd[6].parse::<f64>().unwrap(), want.max_fitness.unwrap());
    assert_eq!(Some(odd[4].parse::<f64>().unwrap()), want.coverage);
    assert_eq!(odd[8], if want.solved.unwrap() { "1" } else { "0" });
    let projected = want.projected.as_ref().unwrap();
    assert_eq!(odd[9].parse::<f64>().unwrap(), projected.coverage);
    assert_eq!(
        odd[12].parse::<f64>().unwrap(),
        projected.accumulated_qd_score
    );
    assert_eq!(
        odd[14].parse::<f64>().unwrap(),
        want.duration_ms as f64 / 1000.0
    );

    let finals = parse(&report.final_csv).unwrap();
    assert_eq!(finals.len(), 1 + 12);
    assert!(finals[1..].iter().all(|r| r[3] == "3"));

    let at_one = build_report(
        &data,
        &ReportOptions {
            generation: Some(1),
            ..ReportOptions::default()
        },
    )
    .unwrap();
    let finals = parse(&at_one.final_csv).unwrap();
    assert!(finals[1..].iter().all(|r| r[3] == "1"));
    assert_eq!(parse(&at_one.generations_csv).unwrap().len(), 1 + 12 * 2);

    let err = build_report(
        &data,
        &ReportOptions {
            generation: Some(4),
            ..ReportOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(
        err,
        ReportError::GenerationBeyond {
            requested: 4,
            last: 3,
            ..
        }
    ));
}

#[test]
fn pairs_are_every_descriptor_pair_tested_as_mann_whitney_u_does() {
    let data = study();
    for metric in [Metric::MaxFitness, Metric::Coverage, Metric::Solved] {
        let report = build_report(
            &data,
            &ReportOptions {
                metric,
                generation: None,
            },
        )
        .unwrap();
        let pairs: Vec<(&str, &str)> = report
            .tests
            .iter()
            .map(|t| (t.a.as_str(), t.b.as_str()))
            .collect();
        assert_eq!(pairs, vec![(A, B), (A, C), (B, C)]);
        let values = |label: &str| -> Vec<f64> {
            data.runs
                .iter()
                .filter(|r| r.descriptor() == label)
                .map(|r| metric.value(r.last().unwrap()).unwrap())
                .collect()
        };
        for t in &report.tests {
            let want =
                mann_whitney_u(&values(&t.a), &values(&t.b), pairwise::TEST_OPTIONS).unwrap();
            assert_eq!(t.test, want);
            assert_eq!(t.env, "point_maze");
        }
        let rows = parse(&pairwise::tests_csv(&report.tests)).unwrap();
        assert_eq!(rows[0], pairwise::TEST_COLUMNS.to_vec());
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[2][2], C);
        assert_eq!(rows[1][10].parse::<f64>().unwrap(), report.tests[0].test.p);
        assert_eq!(
            rows[1][5].parse::<f64>().unwrap(),
            report.tests[0].test.rank_sum1
        );
    }
}

#[test]
fn grouping_uses_env_and_descriptor_axes_or_the_other_axes_labels() {
    let with_env = run(0, &[("env", "maze-x"), ("descriptor", "D")], 1, 1, 0.0, 0.0);
    assert_eq!(with_env.env(), "maze-x");
    assert_eq!(with_env.descriptor(), "D");
    let other = run(
        0,
        &[("lr", "0.1"), ("env", "e"), ("batch", "32")],
        1,
        1,
        0.0,
        0.0,
    );
    assert_eq!(other.env(), "e");
    assert_eq!(other.descriptor(), "0.1 / 32");
    let none = run(0, &[], 1, 1, 0.0, 0.0);
    assert_eq!(none.env(), "point_maze");
    assert_eq!(none.descriptor(), "all");

    let mut data = study();
    for r in data.runs.iter_mut().filter(|r| r.seed == 0) {
        r.labels.insert(0, ("env".to_owned(), "other".to_owned()));
    }
    let groups = tables::group_runs(&data);
    assert_eq!(
        groups.iter().map(|g| g.env.as_str()).collect::<Vec<_>>(),
        ["other", "point_maze"]
    );
    assert!(groups.iter().all(|g| g.descriptors.len() == 3));
    assert_eq!(groups[0].descriptors[0].runs, vec![0]);
    assert_eq!(groups[1].descriptors[0].runs, vec![1, 2, 3]);
    assert_eq!(data.axes(), vec!["env".to_owned(), "descriptor".to_owned()]);
}

#[test]
fn final_and_runtime_tables_summarise_each_descriptor() {
    let mut data = study();
    data.runs[0].finished = false;
    data.not_started = 2;
    let report = build_report(&data, &ReportOptions::default()).unwrap();
    assert_eq!(report.unfinished, 3);
    let row = &report.final_rows[0];
    assert_eq!(
        (row.env.as_str(), row.descriptor.as_str()),
        ("point_maze", A)
    );
    let values: Vec<f64> = data.runs[..4]
        .iter()
        .map(|r| r.last().unwrap().max_fitness.unwrap())
        .collect();
    let mean = values.iter().sum::<f64>() / 4.0;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 3.0;
    assert_eq!(row.mean, Some(mean));
    assert!((row.std.unwrap() - var.sqrt()).abs() < 1e-12);
    assert_eq!((row.n, row.runs), (4, 4));

    assert_eq!(report.runtime.envs, vec!["point_maze".to_owned()]);
    assert_eq!(report.runtime.descriptors, vec![A, B, C]);
    // Generations 0..=3 take 1.5, 1.51, 1.52, 1.53 s.
    let s = report.runtime.seconds[0][0].unwrap();
    assert!((s - 1.515).abs() < 1e-12, "{s}");
    let rows = parse(&tables::runtime_csv(&report.runtime)).unwrap();
    assert_eq!(rows[0], vec!["descriptor", "point_maze"]);
    assert_eq!(rows[3][0], C);

    let md = render::markdown(&report);
    assert!(md.contains("1 unfinished (reported"), "{md}");
    assert!(md.contains("2 without a committed generation"));
    // Thesis columns: Table 6.3 and A.3 for PointMaze; A.4's Random BD row.
    assert!(md.contains("thesis 6.3 point_maze"));
    assert!(md.contains("| 7.0800 |"), "{md}");
    assert!(md.contains("0.5710"));
    assert!(md.contains("Table A.4"));
    assert!(md.contains("Odd, \"quoted\" label"));

    // An `env` axis labelled otherwise is matched on the runs' configured env.name.
    for r in &mut data.runs {
        r.labels
            .insert(0, ("env".to_owned(), "PointMaze".to_owned()));
    }
    let report = build_report(&data, &ReportOptions::default()).unwrap();
    assert_eq!(report.final_rows[0].env, "PointMaze");
    let md = render::markdown(&report);
    assert!(md.contains("thesis 6.3 point_maze") && md.contains("0.5710"));
}

#[test]
fn no_thesis_values_for_other_environments_or_metrics() {
    let mut data = study();
    for r in &mut data.runs {
        r.env_name = "walker2d_like".to_owned();
    }
    let report = build_report(&data, &ReportOptions::default()).unwrap();
    let md = render::markdown(&report);
    assert!(!md.contains("0.5710") && !md.contains("Table A.4") && !md.contains("7.0800"));
    let data = study();
    let report = build_report(
        &data,
        &ReportOptions {
            metric: Metric::Coverage,
            generation: None,
        },
    )
    .unwrap();
    assert!(render::table_a4(&report).is_none());
    assert!(
        render::tests_table(&report)
            .rows
            .iter()
            .all(|r| r[11].is_empty())
    );
}

#[test]
fn svgs_are_svg_with_labels_legends_and_bars() {
    let data = study();
    let report = build_report(&data, &ReportOptions::default()).unwrap();
    let svgs = report.svgs().unwrap();
    let names: Vec<&str> = svgs.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "cd_point_maze.svg",
            "curves_point_maze_coverage.svg",
            "curves_point_maze_qd_score.svg",
            "curves_point_maze_max_fitness.svg",
            "curves_point_maze_projected_coverage.svg",
            "curves_point_maze_projected_qd_score.svg",
            "curves_point_maze_accumulated_projected_coverage.svg",
            "curves_point_maze_accumulated_projected_qd_score.svg",
        ]
    );
    let escaped_c = render::html_escape(C);
    for (name, svg) in &svgs {
        assert!(
            svg.starts_with("<svg"),
            "{name}: {}",
            &svg[..40.min(svg.len())]
        );
        assert!(svg.trim_end().ends_with("</svg>"), "{name}");
        assert!(svg.contains("<text"), "{name}");
        assert!(svg.contains(A) && svg.contains(B), "{name}");
        assert!(
            svg.contains(&escaped_c) || svg.contains(&C.replace('"', "&quot;")),
            "{name}"
        );
    }
    let curves = &svgs[3].1;
    assert!(curves.contains(&format!("{A} (4 seeds)")));
    assert!(curves.contains("generation") && curves.contains("max_fitness"));
    assert!(curves.contains("<polygon") || curves.contains("<path"));
    // The bands: 1000 resamples, deterministic.
    assert_eq!(
        report.curves,
        build_report(&data, &ReportOptions::default())
            .unwrap()
            .curves
    );
    let band = &report.curves[2].series[0].band;
    assert!(band.lower.iter().zip(&band.mean).all(|(l, m)| l <= m));
    let html = render::html(&report, &svgs);
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert_eq!(html.matches("<svg").count(), 8);
    assert!(html.contains(&escaped_c));
}

#[test]
fn cd_diagram_draws_a_bar_per_clique() {
    let data = study();
    let report = build_report(&data, &ReportOptions::default()).unwrap();
    let d = &report.diagrams[0];
    assert_eq!(d.diagram.labels, vec![A, B, C]);
    let svg = svg::cd_svg(d, "max_fitness").unwrap();
    // Bars are drawn 3 px wide; the axis, ticks and leaders are 1 px.
    let bars = svg.matches("stroke-width=\"3\"").count();
    assert_eq!(bars, d.diagram.cliques.len(), "{svg}");
}

#[test]
fn thesis_tables_parse_and_map_the_shipped_labels() {
    let t = thesis::tables().unwrap();
    assert!(t.about.contains("never tune"));
    for label in [
        "Occupancy L1",
        "Occupancy Sinkhorn",
        "Signature 3",
        "Custom BD",
        "Last state-action",
        "20 snapshots",
        "Random BD",
    ] {
        assert!(thesis::thesis_key(label).is_some(), "{label}");
        assert!(thesis::seconds_per_generation("point_maze", label).is_some());
    }
    assert_eq!(
        thesis::p_value("Random BD", "Occupancy Sinkhorn"),
        Some(0.571)
    );
    assert_eq!(thesis::p_value("Occupancy L1", "Occupancy L1"), Some(1.0));
    assert_eq!(thesis::p_value("Mine", "Random BD"), None);
    assert_eq!(thesis::solved_of_10("Custom BD"), Some(10));
    assert_eq!(
        thesis::best_fitness("Random BD").map(<[f64]>::len),
        Some(10)
    );
    assert_eq!(
        thesis::seconds_per_generation("ant_maze", "Signature 3"),
        None
    );
    assert_eq!(
        thesis::seconds_per_generation("ant_maze", "Signature 2"),
        Some(47.41)
    );
}

#[test]
fn empty_study_is_an_error() {
    let mut data = study();
    data.runs.clear();
    data.not_started = 3;
    let err = build_report(&data, &ReportOptions::default()).unwrap_err();
    assert!(matches!(err, ReportError::NoCommittedGeneration { .. }));
}

mod store {
    use super::*;
    use crate::storage::{Blob2d, NewRun, PlannedRunRecord, RunState, Store, StudyRecord};

    fn config(descriptor: &str) -> String {
        format!("seed = 1\n[env]\nname = \"point_maze\"\n[descriptor]\nkind = \"{descriptor}\"\n")
    }

    /// A study of two descriptors x three seeds; run 5 is never created, run 4 stops after
    /// two generations, the others commit three and finish.
    async fn tiny_study(store: &Store) {
        let labels = ["Custom BD", "Last, \"state\"-action"];
        let mut runs = Vec::new();
        for (d, label) in labels.into_iter().enumerate() {
            for seed in 0..3u64 {
                runs.push(PlannedRunRecord {
                    position: runs.len() as u64,
                    labels: vec![("descriptor".to_owned(), label.to_owned())],
                    seed,
                    config_toml: config(if d == 0 {
                        "final_xy"
                    } else {
                        "last_state_action"
                    }),
                    run_id: None,
                });
            }
        }
        store
            .create_study(&StudyRecord {
                study_id: "st".to_owned(),
                name: "tiny study".to_owned(),
                plan_toml: String::new(),
                plan_path: "plan.toml".to_owned(),
                cli_sets: vec![],
                created_at_ms: 1,
                runs: runs.clone(),
            })
            .await
            .unwrap();
        for planned in &runs[..5] {
            let run_id = format!("r{}", planned.position);
            store
                .create_run(&NewRun {
                    run_id: run_id.clone(),
                    config_toml: planned.config_toml.clone(),
                    seed: planned.seed,
                    generations_total: 3,
                    spec_hash: "h".to_owned(),
                    created_at_ms: 1,
                    archive_centroids: Blob2d {
                        dim: 2,
                        data: vec![0.0, 0.0, 1.0, 1.0],
                    },
                    occupancy_centroids: None,
                    projected_centroids: None,
                    population: None,
                })
                .await
                .unwrap();
            store
                .link_study_run("st", planned.position, &run_id)
                .await
                .unwrap();
            let generations = if planned.position == 4 { 2 } else { 3 };
            for g in 0..generations {
                let fitness = -50.0 + 10.0 * planned.position as f64 + g as f64;
                store
                    .commit_generation(&run_id, &record(g, fitness, 0.5), &[], None)
                    .await
                    .unwrap();
            }
            if planned.position != 4 {
                store
                    .set_state(&run_id, RunState::Finished, 2)
                    .await
                    .unwrap();
            }
        }
    }

    #[tokio::test]
    async fn a_study_in_sqlite_reports_end_to_end() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("s.sqlite")).await.unwrap();
        tiny_study(&store).await;

        let data = load_study(&store, "st").await.unwrap();
        assert_eq!(data.runs.len(), 5);
        assert_eq!(data.not_started, 1);
        assert_eq!(data.unfinished(), 2);
        let report = build_report(&data, &ReportOptions::default()).unwrap();
        let out = dir.path().join("out").join("nested");
        let written = report.write_to(&out).unwrap();
        let names: Vec<String> = written
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        for want in [
            "generations.csv",
            "final.csv",
            "tests.csv",
            "runtime.csv",
            "report.md",
            "index.html",
            "cd_point_maze.svg",
            "curves_point_maze_coverage.svg",
            "curves_point_maze_qd_score.svg",
            "curves_point_maze_max_fitness.svg",
        ] {
            assert!(names.iter().any(|n| n == want), "{want} in {names:?}");
        }
        let read = |name: &str| parse(&std::fs::read_to_string(out.join(name)).unwrap()).unwrap();

        let generations = read("generations.csv");
        assert_eq!(generations[0][0], "descriptor");
        assert_eq!(generations.len(), 1 + 4 * 3 + 2);
        let finals = read("final.csv");
        assert_eq!(finals.len(), 1 + 5);
        let unfinished = finals.iter().find(|r| r[2] == "r4").unwrap();
        assert_eq!(unfinished[0], "Last, \"state\"-action");
        assert_eq!(unfinished[3], "1");
        assert_eq!(unfinished[6].parse::<f64>().unwrap(), -50.0 + 40.0 + 1.0);

        let tests = read("tests.csv");
        assert_eq!(tests.len(), 2);
        assert_eq!(
            tests[1][..3],
            ["point_maze", "Custom BD", "Last, \"state\"-action"]
        );
        assert_eq!((tests[1][3].as_str(), tests[1][4].as_str()), ("3", "2"));
        let want = mann_whitney_u(
            &[-48.0, -38.0, -28.0],
            &[-19.0, -9.0],
            pairwise::TEST_OPTIONS,
        )
        .unwrap();
        assert_eq!(tests[1][10].parse::<f64>().unwrap(), want.p);
        assert_eq!(tests[1][7].parse::<f64>().unwrap(), want.u);

        let runtime = read("runtime.csv");
        assert_eq!(runtime[0], ["descriptor", "point_maze"]);
        assert_eq!(runtime.len(), 3);

        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(md.contains("tiny study") && md.contains("1 unfinished (reported"));
        assert!(md.contains("(cd_point_maze.svg)"));
        let html = std::fs::read_to_string(out.join("index.html")).unwrap();
        assert_eq!(html.matches("<svg").count(), 8);

        let beyond = build_report(
            &data,
            &ReportOptions {
                generation: Some(2),
                ..ReportOptions::default()
            },
        )
        .unwrap_err();
        assert!(
            beyond
                .to_string()
                .contains("run r4's last committed generation 1"),
            "{beyond}"
        );
        store.close().await;
    }

    /// The CLI writes the same files and fails with exit code 1 on bad arguments.
    #[test]
    fn the_cli_writes_the_report_and_refuses_bad_arguments() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("s.sqlite");
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        runtime.block_on(async {
            let store = Store::open(&db).await.unwrap();
            tiny_study(&store).await;
            store.close().await;
        });
        drop(runtime);
        let out = dir.path().join("cli-out");
        let run = |extra: &[&str]| {
            let mut args: Vec<std::ffi::OsString> = ["elites", "report", "--study", "st"]
                .iter()
                .map(Into::into)
                .collect();
            args.extend([
                "--db".into(),
                db.clone().into_os_string(),
                "--out".into(),
                out.clone().into_os_string(),
            ]);
            args.extend(extra.iter().map(Into::into));
            crate::cli::main_with_args(args)
        };
        assert_eq!(
            run(&["--metric", "coverage"]),
            std::process::ExitCode::SUCCESS
        );
        let tests = std::fs::read_to_string(out.join("tests.csv")).unwrap();
        assert_eq!(parse(&tests).unwrap().len(), 2);
        assert_eq!(run(&["--metric", "nope"]), std::process::ExitCode::FAILURE);
        assert_eq!(run(&["--generation", "2"]), std::process::ExitCode::FAILURE);
        assert_eq!(run(&["--generation", "1"]), std::process::ExitCode::SUCCESS);
    }

    #[tokio::test]
    async fn unknown_and_unstarted_studies_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("s.sqlite")).await.unwrap();
        let err = load_study(&store, "nope").await.unwrap_err();
        assert!(matches!(err, ReportError::UnknownStudy { .. }), "{err}");
        assert!(err.to_string().contains("no study nope"));
        store
            .create_study(&StudyRecord {
                study_id: "empty".to_owned(),
                name: "e".to_owned(),
                plan_toml: String::new(),
                plan_path: String::new(),
                cli_sets: vec![],
                created_at_ms: 1,
                runs: vec![PlannedRunRecord {
                    position: 0,
                    labels: vec![],
                    seed: 0,
                    config_toml: config("final_xy"),
                    run_id: None,
                }],
            })
            .await
            .unwrap();
        let err = load_study(&store, "empty").await.unwrap_err();
        assert!(
            matches!(err, ReportError::NoCommittedGeneration { runs: 1, .. }),
            "{err}"
        );
        store.close().await;
    }
}
