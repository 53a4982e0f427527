//! Tests of the report's outputs; expected values are worked out by hand in
//! the comments.

use std::fs;
use std::path::{Path, PathBuf};

use super::naming::{href, slug};
use super::strobe::{Camera, strobe_rows};
use super::svg::tick_formatter;
use super::*;
use crate::test_util::hand_trace;

/// A fresh, empty test directory under the system temp dir.
fn test_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "robot-arm-report-test-{}-{name}",
        std::process::id()
    ));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// The (trimmed) contents of the SVG's `<text>` elements.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|s| {
            let body = &s[s.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_string())
        })
        .collect()
}

/// A realistic-looking run with `n` rows.
fn synthetic_trace(scenario: &str, scheduler: &str, n: usize, moving: bool) -> RunTrace {
    let path: Vec<[f64; 3]> = (0..=200)
        .map(|i| {
            let a = i as f64 / 200.0 * std::f64::consts::TAU;
            [0.6 + 0.2 * a.cos(), 0.2 * a.sin(), 0.3]
        })
        .collect();
    let rows = (0..n)
        .map(|k| {
            let t = k as f64 * 0.5;
            let a = t / (n as f64 * 0.5) * std::f64::consts::TAU;
            let reference = [0.6 + 0.2 * a.cos(), 0.2 * a.sin(), 0.3];
            let ee = [
                reference[0] + 0.01 * (3.0 * a).sin(),
                reference[1] + 0.005,
                reference[2] - 0.004 * a.cos(),
            ];
            let err = ((ee[0] - reference[0]).powi(2)
                + (ee[1] - reference[1]).powi(2)
                + (ee[2] - reference[2]).powi(2))
            .sqrt();
            TraceRow {
                t,
                q: [a.sin(), 0.3 + 0.2 * a.cos(), -0.6, 0.1 * a.sin()],
                qd: [0.1, 0.0, -0.1, 0.05],
                v: [5.0 * a.cos(), 12.0, -3.0, 0.5 * k as f64 % 7.0],
                ee,
                reference,
                tracking_error: err,
                clearance: 0.05 + 0.1 * (a - 1.0).abs(),
                weight_q: 10.0,
                weight_r: if (a - 1.0).abs() < 0.5 { 1.3 } else { 0.0 },
                objective: 0.1 * k as f64,
                sqp_iterations: 2 + k % 3,
                qp_iterations: 0,
                line_search_trials: 2 + k % 3,
                step_length: 1.0,
                solve_us: 200.0 + (k * 37 % 100) as f64,
                status: "converged".into(),
            }
        })
        .collect();
    RunTrace {
        scenario: scenario.into(),
        scheduler: scheduler.into(),
        sample_time: 0.5,
        path,
        obstacles: vec![
            ObstacleTrace {
                center: [0.8, 0.05, 0.3],
                radius: 0.08,
                velocity: [0.0; 3],
            },
            ObstacleTrace {
                center: [0.4, -0.2, 0.25],
                radius: 0.05,
                velocity: if moving { [0.0, 0.004, 0.0] } else { [0.0; 3] },
            },
        ],
        rows,
        fallbacks: 0,
        arm: crate::ArmParams::default(),
    }
}

#[test]
fn plots_are_written_with_axis_labels() {
    let dir = test_dir("plots");
    let trace = synthetic_trace("obstacle-on-path", "fuzzy", 40, true);
    let plots = write_plots(&dir, &trace).unwrap();
    assert_eq!(plots.len(), 5);
    let expected: [&[&str]; 5] = [
        &["joint angle q [deg]", "time t [s]", "q1", "q4"],
        &["input voltage V [V]", "time t [s]", "V1", "V4"],
        &[
            "x [m]",
            "y [m]",
            "z [m]",
            "x-y projection",
            "x-z projection",
            "y-z projection",
            "end-effector",
            "reference path",
            "obstacle (t = 0)",
            "obstacle at t = 19.5 s",
        ],
        &["weight Q", "weight R", "time t [s]"],
        &["tracking error [mm]", "clearance [m]", "time t [s]"],
    ];
    for (p, labels) in plots.iter().zip(expected) {
        let name = p.file_name().unwrap().to_str().unwrap();
        assert!(name.starts_with("obstacle-on-path-fuzzy-"), "{name}");
        assert!(name.ends_with(".svg"));
        let svg = fs::read_to_string(p).unwrap();
        assert!(svg.starts_with("<svg"), "{name}");
        let texts = svg_texts(&svg);
        for l in labels {
            assert!(texts.iter().any(|t| t == l), "{name} lacks {l:?}");
        }
    }
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn csv_header_and_a_row_by_hand() {
    let dir = test_dir("csv");
    let mut trace = hand_trace();
    trace.rows[1].status = "max iterations, \"fallback\"".into();
    trace.rows[2].clearance = f64::INFINITY;
    trace.rows[3].q = [0.25, -1.5, 0.0, 1e-7];
    let path = dir.join("trace.csv");
    write_trace_csv(&path, &trace).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "t,q1,q2,q3,q4,qd1,qd2,qd3,qd4,v1,v2,v3,v4,ee_x,ee_y,ee_z,ref_x,ref_y,ref_z,\
         tracking_error,clearance,weight_q,weight_r,objective,sqp_iterations,qp_iterations,\
         line_search_trials,step_length,solve_us,status"
    );
    assert_eq!(lines.len(), 1 + trace.rows.len());
    // Row 0: t and the 18 array values are zero; error 3, clearance 0.5,
    // Q 10, R 0, objective 0, 1 iteration (no QP iterations, trials or
    // step recorded), 40 µs.
    let zeros = vec!["0.0"; 19].join(",");
    assert_eq!(
        lines[1],
        format!("{zeros},3.0,0.5,10.0,0.0,0.0,1,0,0,0.0,40.0,converged")
    );
    assert!(
        lines[2].ends_with(",\"max iterations, \"\"fallback\"\"\""),
        "{}",
        lines[2]
    );
    assert!(lines[3].starts_with("1.0,0.0,0.0,0.0,0.0,"), "{}", lines[3]);
    assert!(lines[3].contains(",0.0,inf,10.0,"), "{}", lines[3]);
    assert!(
        lines[4].starts_with("1.5,0.25,-1.5,0.0,1e-7,"),
        "{}",
        lines[4]
    );
    assert!(text.ends_with('\n'));
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn summary_json_has_exact_fields() {
    let dir = test_dir("json");
    let path = dir.join("summary.json");
    let mut inf = hand_trace();
    inf.rows
        .iter_mut()
        .for_each(|r| r.clearance = f64::INFINITY);
    let runs = [
        RunSummary::from_trace(&hand_trace()),
        RunSummary::from_trace(&inf),
    ];
    write_summary_json(&path, &runs).unwrap();
    let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
    let obj = v.as_object().unwrap();
    assert_eq!(obj.keys().collect::<Vec<_>>(), ["runs"]);
    let list = v["runs"].as_array().unwrap();
    assert_eq!(list.len(), 2);
    let run = list[0].as_object().unwrap();
    let mut keys: Vec<&str> = run.keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut expected = [
        "scenario",
        "scheduler",
        "steps",
        "rms_tracking_error_m",
        "max_tracking_error_m",
        "min_clearance_m",
        "contact",
        "solve_time_us",
        "sqp_iterations_mean",
        "fallbacks",
    ];
    expected.sort_unstable();
    assert_eq!(keys, expected);
    assert_eq!(run["scenario"], "hand");
    assert_eq!(run["steps"], 4);
    assert_eq!(run["contact"], false);
    assert_eq!(run["rms_tracking_error_m"], 2.5);
    assert_eq!(run["solve_time_us"]["median"], 25.0);
    assert_eq!(run["fallbacks"], 2);
    // Infinite clearance (no obstacles) becomes null.
    assert!(list[1]["min_clearance_m"].is_null());
    fs::remove_dir_all(&dir).unwrap();
}

/// The cells of a comfy-table text table, row by row (rules skipped).
fn table_cells(table: &str) -> Vec<Vec<String>> {
    table
        .lines()
        .filter(|l| l.starts_with('│'))
        .map(|l| {
            l.trim_matches('│')
                .split(['┆', '│'])
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}

#[test]
fn table_contents_by_hand() {
    let runs = [
        RunSummary::from_trace(&hand_trace()),
        RunSummary::from_trace(&synthetic_trace("a-long-scenario-name", "fuzzy", 5, false)),
    ];
    let table = format_table(&runs);
    let cells = table_cells(&table);
    assert_eq!(cells.len(), 3, "{table}");
    assert_eq!(cells[0], COLUMNS.map(String::from).to_vec());
    // hand_trace: RMS 2.5 m = 2500.00 mm, max 4 m, min clearance 0.1 m =
    // 100.0 mm, no contact, median 25 µs, max 40 µs, 3 iterations, 2
    // fallbacks.
    assert_eq!(
        cells[1],
        [
            "hand", "fixed", "2500.00", "4000.00", "100.0", "no", "25", "40", "3.00", "2"
        ]
    );
    assert_eq!(cells[2][0], "a-long-scenario-name");
    // Every line is as wide as the others, and ends with a line break.
    let widths: Vec<usize> = table.lines().map(|l| l.chars().count()).collect();
    assert!(widths.iter().all(|&w| w == widths[0]), "{table}");
    assert!(table.ends_with('\n'));
    // Numbers are right-aligned: the cell's text touches the right border.
    let row = table.lines().find(|l| l.contains("2500.00")).unwrap();
    assert!(row.contains(" 2500.00 ┆"), "{row}");
}

#[test]
fn numbers_in_tables() {
    assert_eq!(fmt_num(f64::NAN, 2), "n/a");
    assert_eq!(fmt_num(f64::NEG_INFINITY, 2), "-inf");
    assert_eq!(fmt_num(-0.001, 2), "0.00");
    assert_eq!(fmt_num(1.005e3, 0), "1005");
}

#[test]
fn html_escapes_names() {
    let dir = test_dir("escape");
    let traces = [
        synthetic_trace("<b>&\"x'", "fixed", 6, false),
        synthetic_trace("<b>&\"x'", "fuzzy", 6, false),
    ];
    let files = write_report(&dir, &traces).unwrap();
    let html = fs::read_to_string(&files.index_html).unwrap();
    assert!(!html.contains("<b>"), "the name reached the page unescaped");
    // In text: minijinja's HTML escaping; in the scene's JSON: its \u
    // escapes, so no `<` closes the script element.
    assert!(html.contains("&lt;b&gt;&amp;&quot;x&#x27;"));
    assert!(html.contains("\\u003cb\\u003e\\u0026"));
    // The slug keeps letters and digits only.
    assert!(files.runs[0].csv.ends_with("b-x-fixed.csv"));
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn index_references_every_file_and_embeds_every_scene() {
    let dir = test_dir("report");
    let traces = [
        synthetic_trace("obstacles-near-path", "fixed", 30, false),
        synthetic_trace("obstacles-near-path", "fuzzy", 30, false),
        synthetic_trace("obstacles-near-path", "fuzzy", 20, true),
        synthetic_trace("alone", "fixed", 10, false),
    ];
    let files = write_report(&dir, &traces).unwrap();
    assert_eq!(files.runs.len(), 4);
    let html = fs::read_to_string(&files.index_html).unwrap();
    for run in &files.runs {
        assert!(run.csv.is_file());
        let csv = run.csv.file_name().unwrap().to_str().unwrap();
        assert!(html.contains(&format!("href=\"{csv}\"")), "{csv}");
        for p in run.plots.iter().chain([&run.strobe]) {
            assert!(p.is_file());
            let name = p.file_name().unwrap().to_str().unwrap();
            assert!(html.contains(&format!("src=\"{name}\"")), "{name}");
        }
    }
    // Duplicate scenario/scheduler got a distinct name.
    assert!(
        files.runs[2]
            .csv
            .ends_with("obstacles-near-path-fuzzy-2.csv")
    );
    // One comparison: the scenario that ran three times, not the one that
    // ran once.
    assert_eq!(files.comparisons.len(), 1);
    let cmp = &files.comparisons[0];
    assert!(cmp.plot.ends_with("obstacles-near-path-compare.svg"));
    assert!(html.contains("src=\"obstacles-near-path-compare.svg\""));
    assert_eq!(cmp.comparison.schedulers, ["fixed", "fuzzy", "fuzzy #2"]);
    assert!(html.contains("fuzzy #2 &minus; fixed"));
    // A canvas, a slider and a scene per run.
    assert_eq!(html.matches("<canvas ").count(), 4);
    assert_eq!(html.matches("type=\"range\"").count(), 4);
    for i in 0..4 {
        assert!(html.contains(&format!(
            "<script type=\"application/json\" id=\"scene-{i}\">"
        )));
    }
    // Nothing is fetched: no http(s) URL in a src or href.
    assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
    assert!(html.contains("href=\"summary.json\""));
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn comparison_differences_by_hand() {
    let a = RunSummary::from_trace(&hand_trace());
    let mut b = a.clone();
    b.scheduler = "fuzzy".into();
    b.rms_tracking_error_m = 2.0; // 2000 mm: 500 mm less
    b.min_clearance_m = 0.25; // 250 mm: 150 mm more
    b.fallbacks = 0; // 2 fewer
    let mut other = a.clone();
    other.scenario = "elsewhere".into();
    let all = [a, other, b];
    let groups = scenario_groups(all.iter().map(|s| s.scenario.as_str()));
    assert_eq!(
        groups,
        [
            ("hand".to_string(), vec![0, 2]),
            ("elsewhere".to_string(), vec![1])
        ]
    );
    let cmps = ScenarioComparison::of_runs(&all);
    assert_eq!(cmps.len(), 1);
    let cmp = &cmps[0];
    assert_eq!(cmp.scenario, "hand");
    assert_eq!(cmp.schedulers, ["fixed", "fuzzy"]);
    let metric = |name: &str| cmp.metrics.iter().find(|m| m.name == name).unwrap();
    let rms = metric("RMS tracking error [mm]");
    assert_eq!(rms.values, [2500.0, 2000.0]);
    assert_eq!(rms.differences, [-500.0]);
    let clear = metric("min clearance [mm]");
    assert!((clear.differences[0] - 150.0).abs() < 1e-9);
    assert_eq!(metric("fallbacks").differences, [-2.0]);
    assert_eq!(metric("median solve time [µs]").differences, [0.0]);
}

#[test]
fn strobe_times_by_hand() {
    // 110 rows 0.5 s apart: span 54.5 s, 54.5 / 8 = 6.8 -> every 10 s, rows
    // 0, 20, ..., 100 (t = 0 ... 50 s), then the last row (t = 54.5 s, 4.5 s
    // after the last pose, more than 0.4 * 10 s).
    let trace = synthetic_trace("s", "fixed", 110, false);
    let (interval, rows) = strobe_rows(&trace);
    assert_eq!(interval, 10.0);
    assert_eq!(rows, [0, 20, 40, 60, 80, 100, 109]);
    // 11 rows: span 5 s, 0.625 -> every 1 s: rows 0, 2, ..., 10.
    let trace = synthetic_trace("s", "fixed", 11, false);
    assert_eq!(strobe_rows(&trace), (1.0, vec![0, 2, 4, 6, 8, 10]));
    assert_eq!(strobe_rows(&RunTrace::default()), (0.0, vec![]));
}

#[test]
fn top_camera_looks_down_the_z_axis() {
    let (right, up, depth) = Camera::TOP.project([0.3, -0.2, 0.5]);
    assert!((right - 0.3).abs() < 1e-12 && (up + 0.2).abs() < 1e-12);
    // Higher points are nearer the camera.
    assert!((depth + 0.5).abs() < 1e-12);
}

#[test]
fn scene_holds_kinematics_and_the_least_clearance() {
    let mut trace = synthetic_trace("s", "fixed", 12, true);
    trace.rows[3].q = [0.0; 4];
    let scene = Scene::from_trace(&trace);
    assert_eq!(scene.t.len(), 12);
    assert_eq!(scene.joints.len(), 12);
    // q = 0: stretched along x, tip at l2 + l3 + l4 = 1.2 m.
    assert_eq!(scene.joints[3][4], [1.2, 0.0, 0.0]);
    assert_eq!(scene.joints[3][0], [0.0, 0.0, -0.3]);
    // The moving obstacle (0.004 m/s along y) at row 10, t = 5 s: y = -0.2
    // + 0.02.
    let c = scene.obstacles[1].centers[10];
    assert!((c[1] + 0.18).abs() < 1e-9, "{c:?}");
    assert!(scene.obstacles[1].moving && !scene.obstacles[0].moving);
    let least = scene.least.unwrap();
    let by_geometry = trace.least_clearance().unwrap();
    assert_eq!(
        (least.frame, least.link),
        (by_geometry.row, by_geometry.clearance.link)
    );
}

#[test]
fn stills_and_comparison_plots_are_svg_with_labels() {
    let dir = test_dir("still");
    let fixed = synthetic_trace("obstacle-on-path", "fixed", 40, true);
    let fuzzy = synthetic_trace("obstacle-on-path", "fuzzy", 40, true);
    let strobe = dir.join("strobe.svg");
    write_strobe(&strobe, &fixed).unwrap();
    let svg = fs::read_to_string(&strobe).unwrap();
    let texts = svg_texts(&svg);
    for l in [
        "oblique view",
        "top view (x-y)",
        "reference path",
        "t = 0 s",
        "t = 20 s",
    ] {
        assert!(texts.iter().any(|t| t == l), "still lacks {l:?}: {texts:?}");
    }
    assert!(texts.iter().any(|t| t.starts_with("least clearance ")));
    let cmp = dir.join("compare.svg");
    write_comparison_plot(&cmp, &[&fixed, &fuzzy]).unwrap();
    let texts = svg_texts(&fs::read_to_string(&cmp).unwrap());
    for l in [
        "tracking error [mm]",
        "clearance [m]",
        "weight Q",
        "weight R",
        "fixed",
        "fuzzy",
    ] {
        assert!(texts.iter().any(|t| t == l), "comparison lacks {l:?}");
    }
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tick_labels_have_no_negative_zero() {
    let f = tick_formatter(1.2);
    assert_eq!(f(&-0.00001), "0.0");
    assert_eq!(f(&-0.2), "-0.2");
    assert_eq!(tick_formatter(50.0)(&10.0), "10");
    assert_eq!(tick_formatter(0.05)(&0.005), "0.005");
}

#[test]
fn slug_and_href() {
    assert_eq!(slug("Obstacle on path", "fuzzy"), "obstacle-on-path-fuzzy");
    assert_eq!(slug("--a__b--", ""), "a-b");
    assert_eq!(slug("", ""), "run");
    let d = Path::new("/tmp/out");
    assert_eq!(href(d, &d.join("a b.svg")), "a%20b.svg");
    assert_eq!(href(d, Path::new("sub/x.csv")), "sub/x.csv");
}

#[test]
fn report_for_four_runs_is_fast() {
    let dir = test_dir("speed");
    let traces: Vec<RunTrace> = [
        ("obstacles-near-path", "fixed"),
        ("obstacles-near-path", "fuzzy"),
        ("obstacle-on-path", "fixed"),
        ("obstacle-on-path", "fuzzy"),
    ]
    .iter()
    .map(|(s, k)| synthetic_trace(s, k, 110, true))
    .collect();
    let start = std::time::Instant::now();
    write_report(&dir, &traces).unwrap();
    let elapsed = start.elapsed();
    // Generous bound: debug builds on a slow CI machine.
    assert!(elapsed.as_secs_f64() < 5.0, "{elapsed:?}");
    fs::remove_dir_all(&dir).unwrap();
}
