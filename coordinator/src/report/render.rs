//! `report.md` and `index.html`: the same tables, as Markdown (linking the SVGs) and as
//! one self-contained HTML page (SVGs inlined). Thesis values sit in columns of their own.

use super::Report;
use super::metric::Metric;
use super::thesis;

/// A table to print: a title, a header and rows of as many cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Section title.
    pub title: String,
    /// A sentence under the title.
    pub note: String,
    /// Column heads.
    pub header: Vec<String>,
    /// Cells.
    pub rows: Vec<Vec<String>>,
}

/// A number for a table: four significant decimals, `—` for none.
fn fmt(value: Option<f64>) -> String {
    match value {
        None => "—".to_owned(),
        Some(v) if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-3) => format!("{v:.3e}"),
        Some(v) => format!("{v:.4}"),
    }
}

fn mean_pm_std(mean: Option<f64>, std: Option<f64>) -> String {
    match (mean, std) {
        (Some(m), Some(s)) => format!("{} ± {}", fmt(Some(m)), fmt(Some(s))),
        (m, _) => fmt(m),
    }
}

/// The final-generation table (mean ± std of the metric; solved seeds), with the thesis's
/// Table A.4 and Figure 6.6(a) values for PointMaze.
pub fn final_table(report: &Report) -> Table {
    let metric = report.metric;
    let mut header: Vec<String> = ["env", "descriptor", "runs", "n"]
        .map(str::to_owned)
        .to_vec();
    header.push(format!("{metric} mean ± std"));
    header.push("solved".to_owned());
    header.push("thesis A.4 best fitness".to_owned());
    header.push("thesis Fig. 6.6a solved of 10".to_owned());
    let rows = report
        .final_rows
        .iter()
        .map(|r| {
            let point_maze = report.env_name(&r.env) == thesis::POINT_MAZE;
            let thesis_fitness = thesis::best_fitness(&r.descriptor)
                .filter(|_| point_maze && metric == Metric::MaxFitness)
                .map(|v| {
                    let (m, s) = super::tables::mean_std(v);
                    mean_pm_std(m, s)
                });
            let thesis_solved = thesis::solved_of_10(&r.descriptor)
                .filter(|_| point_maze)
                .map(|s| format!("{s}/10"));
            let solved = if r.solved.1 == 0 {
                "—".to_owned()
            } else {
                format!("{}/{}", r.solved.0, r.solved.1)
            };
            vec![
                r.env.clone(),
                r.descriptor.clone(),
                r.runs.to_string(),
                r.n.to_string(),
                mean_pm_std(r.mean, r.std),
                solved,
                thesis_fitness.unwrap_or_default(),
                thesis_solved.unwrap_or_default(),
            ]
        })
        .collect();
    Table {
        title: "Final generation".to_owned(),
        note: format!(
            "{metric} at each run's reported generation ({}): mean ± sample standard \
             deviation over seeds; solved: runs solved of runs whose environment defines it.",
            report.generation_note()
        ),
        header,
        rows,
    }
}

/// The tests table, with Table A.3's p-value for PointMaze's best fitness.
pub fn tests_table(report: &Report) -> Table {
    let header = [
        "env",
        "a",
        "b",
        "n_a",
        "n_b",
        "R_a",
        "R_b",
        "U",
        "σ",
        "z",
        "p",
        "thesis A.3 p",
    ]
    .map(str::to_owned)
    .to_vec();
    let rows = report
        .tests
        .iter()
        .map(|t| {
            let thesis_p = thesis::p_value(&t.a, &t.b).filter(|_| {
                report.env_name(&t.env) == thesis::POINT_MAZE && report.metric == Metric::MaxFitness
            });
            vec![
                t.env.clone(),
                t.a.clone(),
                t.b.clone(),
                t.test.n1.to_string(),
                t.test.n2.to_string(),
                fmt(Some(t.test.rank_sum1)),
                fmt(Some(t.test.rank_sum2)),
                fmt(Some(t.test.u)),
                fmt(Some(t.test.sigma)),
                fmt(Some(t.test.z)),
                fmt(Some(t.test.p)),
                thesis_p.map(|p| fmt(Some(p))).unwrap_or_default(),
            ]
        })
        .collect();
    Table {
        title: "Mann–Whitney U tests".to_owned(),
        note: format!(
            "Two-sided, tie-corrected normal approximation with continuity correction, of \
             {} at the reported generation over seeds; U = max(U_a, U_b).",
            report.metric
        ),
        header,
        rows,
    }
}

/// Table A.4 beside our test of the same pair (PointMaze, best fitness), if we have it.
pub fn table_a4(report: &Report) -> Option<Table> {
    if report.metric != Metric::MaxFitness {
        return None;
    }
    let ours = report.tests.iter().find(|t| {
        report.env_name(&t.env) == thesis::POINT_MAZE && thesis::is_table_a4_pair(&t.a, &t.b)
    })?;
    // The thesis's R1 is Random BD's rank sum, whichever side of our pair it is.
    let (r_random, r_sinkhorn) = if thesis::thesis_key(&ours.a) == Some("random_bd") {
        (ours.test.rank_sum1, ours.test.rank_sum2)
    } else {
        (ours.test.rank_sum2, ours.test.rank_sum1)
    };
    let a4 = &thesis::tables()?.table_a_4_point_maze_best_fitness;
    let rows = [
        ("R1 (Random BD)", r_random, a4.r1),
        ("R2 (Occupancy Sinkhorn)", r_sinkhorn, a4.r2),
        ("U", ours.test.u, a4.u),
        ("μ", ours.test.mu, a4.mu),
        ("σ", ours.test.sigma, a4.sigma),
        ("z", ours.test.z, a4.z),
        ("p", ours.test.p, a4.p),
    ]
    .into_iter()
    .map(|(name, o, t)| vec![name.to_owned(), fmt(Some(o)), fmt(Some(t))])
    .collect();
    Some(Table {
        title: "Table A.4: Random BD against Occupancy Sinkhorn".to_owned(),
        note: "Ours (U is the larger of U_a, U_b) beside the thesis's (its U is the smaller)."
            .to_owned(),
        header: vec![
            "quantity".to_owned(),
            "ours".to_owned(),
            "thesis".to_owned(),
        ],
        rows,
    })
}

/// The runtime table (descriptors by environments) with Table 6.3's values.
pub fn runtime_table(report: &Report) -> Table {
    let rt = &report.runtime;
    let mut header = vec!["descriptor".to_owned()];
    for env in &rt.envs {
        header.push(env.clone());
        header.push(format!("thesis 6.3 {}", report.env_name(env)));
    }
    let rows = rt
        .descriptors
        .iter()
        .zip(&rt.seconds)
        .map(|(label, row)| {
            let mut cells = vec![label.clone()];
            for (env, s) in rt.envs.iter().zip(row) {
                cells.push(fmt(*s));
                cells.push(
                    thesis::seconds_per_generation(report.env_name(env), label)
                        .map(|v| fmt(Some(v)))
                        .unwrap_or_default(),
                );
            }
            cells
        })
        .collect();
    Table {
        title: "Runtime".to_owned(),
        note: "Mean wall seconds per generation (this machine) beside Table 6.3 (the \
               thesis's GPU)."
            .to_owned(),
        header,
        rows,
    }
}

/// Every table, in page order.
pub fn all_tables(report: &Report) -> Vec<Table> {
    let mut tables = vec![final_table(report), tests_table(report)];
    tables.extend(table_a4(report));
    tables.push(runtime_table(report));
    tables
}

fn md_cell(text: &str) -> String {
    text.replace('\\', "\\\\")
        .replace('|', "\\|")
        .replace(['\n', '\r'], " ")
}

/// `report.md`.
pub fn markdown(report: &Report) -> String {
    let mut md = String::new();
    md.push_str(&format!("# Report: {}\n\n", md_cell(&report.study.name)));
    for line in report.summary_lines() {
        md.push_str(&format!("- {}\n", md_cell(&line)));
    }
    md.push('\n');
    for table in all_tables(report) {
        md.push_str(&format!(
            "## {}\n\n{}\n\n",
            table.title,
            md_cell(&table.note)
        ));
        if table.rows.is_empty() {
            md.push_str("(none)\n\n");
            continue;
        }
        md.push_str(&format!(
            "| {} |\n|{}\n",
            table
                .header
                .iter()
                .map(|h| md_cell(h))
                .collect::<Vec<_>>()
                .join(" | "),
            " --- |".repeat(table.header.len())
        ));
        for row in &table.rows {
            md.push_str(&format!(
                "| {} |\n",
                row.iter()
                    .map(|c| md_cell(c))
                    .collect::<Vec<_>>()
                    .join(" | ")
            ));
        }
        md.push('\n');
    }
    md.push_str("## Figures\n\n");
    for (title, file) in report.figures() {
        md.push_str(&format!("- [{}]({})\n", md_cell(&title), file));
    }
    md
}

/// Escapes text for HTML.
pub fn html_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `index.html`: the tables and every SVG inlined.
pub fn html(report: &Report, svgs: &[(String, String)]) -> String {
    let mut h = String::new();
    let title = html_escape(&format!("Report: {}", report.study.name));
    h.push_str(&format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{title}</title>\n<style>\nbody {{ font-family: sans-serif; margin: 2em; }}\n\
         table {{ border-collapse: collapse; margin-bottom: 1em; }}\n\
         th, td {{ border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }}\n\
         th {{ background: #eee; }}\nfigure {{ margin: 1em 0; }}\n</style>\n</head>\n<body>\n\
         <h1>{title}</h1>\n<ul>\n"
    ));
    for line in report.summary_lines() {
        h.push_str(&format!("<li>{}</li>\n", html_escape(&line)));
    }
    h.push_str("</ul>\n");
    for table in all_tables(report) {
        h.push_str(&format!(
            "<h2>{}</h2>\n<p>{}</p>\n",
            html_escape(&table.title),
            html_escape(&table.note)
        ));
        if table.rows.is_empty() {
            h.push_str("<p>(none)</p>\n");
            continue;
        }
        h.push_str("<table>\n<tr>");
        for head in &table.header {
            h.push_str(&format!("<th>{}</th>", html_escape(head)));
        }
        h.push_str("</tr>\n");
        for row in &table.rows {
            h.push_str("<tr>");
            for cell in row {
                h.push_str(&format!("<td>{}</td>", html_escape(cell)));
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</table>\n");
    }
    h.push_str("<h2>Figures</h2>\n");
    for ((title, _), (_, svg)) in report.figures().iter().zip(svgs) {
        h.push_str(&format!(
            "<figure>\n{}\n<figcaption>{}</figcaption>\n</figure>\n",
            strip_xml_declaration(svg),
            html_escape(title)
        ));
    }
    h.push_str("</body>\n</html>\n");
    h
}

fn strip_xml_declaration(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(at) => &svg[at..],
        None => svg,
    }
}
