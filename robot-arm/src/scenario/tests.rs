//! Scenario loading: the shipped files, and every malformed case's message.

use super::*;
use approx::assert_relative_eq;

fn shipped(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

const RECTANGLE: &str = r#"
name = "t"
[path]
kind = "polyline"
closed = true
points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2], [0.6, 0.3, 0.6], [0.6, -0.3, 0.6]]
speed = 0.04
"#;

/// The error message of loading `text` as `bad.toml`.
fn message(text: &str) -> String {
    let err = Scenario::from_str(text, "bad.toml").expect_err("the scenario should be refused");
    let msg = err.to_string();
    assert!(
        msg.starts_with("bad.toml: "),
        "the message must name the file: {msg}"
    );
    msg
}

fn assert_contains(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "expected {p:?} in: {msg}");
    }
}

#[test]
fn the_paper_scenarios_load_with_the_spec_values() {
    let s = Scenario::load(shipped("obstacles-near-path.toml")).unwrap();
    assert_eq!(s.name, "obstacles-near-path");
    assert_eq!(s.controller.weights, CostWeights { q: 10.0, r: 0.8 });
    assert_eq!(
        (
            s.controller.prediction_horizon,
            s.controller.control_horizon
        ),
        (5, 1)
    );
    assert_eq!(s.controller.sample_time, 0.5);
    assert_eq!(s.controller.scheduler, None);
    assert_eq!(s.controller.clearance_constraint, None);
    assert_eq!(s.steps(), 110);
    assert_eq!(s.simulation.plant_substeps, 50);
    assert_relative_eq!(s.path.duration(), 50.0, epsilon = 1e-10);
    assert_eq!(s.obstacles.len(), 2);
    assert_eq!(s.obstacles[1].center, Vector3::new(0.6, 0.4, 0.4));
    assert_eq!(s.robot, ArmParams::default());
    let want = [-26.5651, 70.9795, -69.9466, -69.9466];
    for (q, w) in s.start_q.iter().zip(want) {
        assert!((q.to_degrees() - w).abs() < 1e-4);
    }
    assert_eq!(
        s.initial_state().fixed_rows::<4>(4).into_owned(),
        SVector::<f64, 4>::zeros()
    );

    let s = Scenario::load(shipped("obstacle-on-path.toml")).unwrap();
    assert_eq!(s.controller.weights, CostWeights { q: 10.0, r: 1.3 });
    assert_eq!(s.obstacles.len(), 1);
    assert_eq!(s.obstacles[0].center, Vector3::new(0.6, 0.0, 0.2));
    assert_eq!(s.obstacles[0].radius, 0.05);
}

#[test]
fn the_other_shipped_scenarios_load() {
    let s = Scenario::load(shipped("moving-obstacle.toml")).unwrap();
    assert_eq!(s.obstacles[0].velocity, Vector3::new(0.0, 0.0, -0.012));
    assert_eq!(s.controller.scheduler, Some(SchedulerKind::FUZZY));
    let s = Scenario::load(shipped("circle.toml")).unwrap();
    assert_eq!(s.controller.scheduler, Some(SchedulerKind::Fixed));
    assert!(matches!(s.path, Path::Circle(_)));
    assert_relative_eq!(s.path.start(), Vector3::new(0.6, 0.0, 0.2), epsilon = 1e-12);
    assert_eq!(s.plant.link_masses, [2.0, 1.65, 1.1, 0.55]);
    assert_eq!(s.robot.link_masses, ArmParams::default().link_masses);
    assert_eq!(s.plant_dynamics().friction, crate::FrictionLaw::Sign);
    assert_eq!(s.steps(), 70);
}

#[test]
fn defaults_fill_in_a_minimal_file() {
    let s = Scenario::from_str(RECTANGLE, "min.toml").unwrap();
    assert_eq!(s.source, "min.toml");
    assert_eq!(s.controller.sample_time, 0.5);
    assert_eq!(s.controller.prediction_substeps, 5);
    assert_eq!(s.controller.weights, CostWeights::default());
    assert_eq!(s.controller.ranges, DistanceRanges::default());
    assert_relative_eq!(s.simulation.duration, 55.0, epsilon = 1e-9);
    assert!(s.obstacles.is_empty());
    assert!(s.clearance_constraint().unwrap().is_none());
    let settings = s.settings();
    assert_eq!(
        (settings.prediction_horizon, settings.control_horizon),
        (5, 1)
    );
    assert_eq!(s.input_bounds().unwrap().upper()[0], 24.0);
    assert!(s.model().is_ok());
}

#[test]
fn unknown_key_is_refused_with_its_location() {
    let msg = message(&RECTANGLE.replace("speed = 0.04", "speed = 0.04\ncolour = \"red\""));
    assert_contains(&msg, &["unknown field `colour`", "line 8"]);
    let msg = message(&format!("{RECTANGLE}\n[controller]\nhorizon = 5\n"));
    assert_contains(&msg, &["unknown field `horizon`", "prediction_horizon"]);
    let msg = message(&format!(
        "{RECTANGLE}\n[robot]\nlink_length = [0.3, 0.5, 0.4, 0.3]\n"
    ));
    assert_contains(&msg, &["unknown field `link_length`", "link_lengths"]);
    let msg = message(&format!("{RECTANGLE}\n[weather]\nsunny = true\n"));
    assert_contains(&msg, &["unknown field `weather`"]);
}

#[test]
fn wrong_type_is_refused_with_its_location() {
    let msg = message(&format!(
        "{RECTANGLE}\n[[obstacles]]\ncenter = [0.45, 0.0, 0.1]\nradius = \"big\"\n"
    ));
    assert_contains(&msg, &["invalid type", "line 11", "radius"]);
    let msg = message(&format!(
        "{RECTANGLE}\n[controller]\nprediction_horizon = 2.5\n"
    ));
    assert_contains(&msg, &["invalid type", "prediction_horizon"]);
    let msg = message(&RECTANGLE.replace("[0.6, -0.3, 0.6]]", "[0.6, -0.3]]"));
    assert_contains(&msg, &["invalid length 2", "line 6"]);
    let msg = message(&format!(
        "{RECTANGLE}\n[controller]\nscheduler = \"genetic\"\n"
    ));
    assert_contains(&msg, &["unknown variant `genetic`", "fixed", "fuzzy"]);
    let msg = message("name = \"x\"\n");
    assert_contains(&msg, &["missing field `path`"]);
}

#[test]
fn negative_radius_is_refused() {
    let msg = message(&format!(
        "{RECTANGLE}\n[[obstacles]]\ncenter = [0.45, 0.0, 0.1]\nradius = -0.05\n"
    ));
    assert_contains(&msg, &["`obstacles[0].radius`", "negative radius"]);
    let msg = message(&format!(
        "{RECTANGLE}\n[[obstacles]]\ncenter = [0.45, 0.0, 0.1]\nradius = 0.05\n[[obstacles]]\ncenter = [0.0, 0.5, 0.1]\nradius = 0.0\n"
    ));
    assert_contains(&msg, &["`obstacles[1].radius`", "positive"]);
}

#[test]
fn obstacle_intersecting_the_arm_at_the_start_is_refused() {
    // The default start pose (robot-arm/docs/model.md#start-pose) has its
    // elbow at about (0.405, -0.203, 0.473).
    let msg = message(&format!(
        "{RECTANGLE}\n[[obstacles]]\ncenter = [0.4, -0.2, 0.45]\nradius = 0.05\n"
    ));
    assert_contains(&msg, &["`obstacles[0]`", "intersects link", "start pose"]);
    // On the column, below the shoulder.
    let msg = message(&format!(
        "{RECTANGLE}\n[[obstacles]]\ncenter = [0.02, 0.0, -0.1]\nradius = 0.05\n"
    ));
    assert_contains(&msg, &["`obstacles[0]`", "intersects link 1"]);
}

#[test]
fn path_out_of_reach_is_refused() {
    let msg = message(&RECTANGLE.replace("[0.6, 0.3, 0.6]", "[0.6, 0.3, 1.2]"));
    assert_contains(
        &msg,
        &["`path.points[2]`", "out of reach", "1.3748", "1.2000"],
    );
    // Reachable by some pose, but not by the start pose's family.
    let msg = message(&RECTANGLE.replace(
        "[0.6, -0.3, 0.2], [0.6, 0.3, 0.2]",
        "[0.1, 0.0, 0.0], [0.6, 0.3, 0.2]",
    ));
    assert_contains(&msg, &["`path.points[0]`", "no start pose", "out of reach"]);
    let circle = r#"
name = "c"
[path]
kind = "circle"
centre = [0.9, 0.0, 0.4]
radius = 0.3
normal = [0.0, 0.0, 1.0]
speed = 0.04
"#;
    assert_contains(&message(circle), &["`path`", "circle is out of reach"]);
    // A short arm cannot fold its tip back to the shoulder.
    let msg = message(&format!(
        "{}\n[robot]\nlink_lengths = [0.3, 0.9, 0.2, 0.1]\n",
        RECTANGLE.replace("[0.6, 0.3, 0.2]", "[0.0, 0.1, 0.0]")
    ));
    assert_contains(&msg, &["closer than the arm can fold"]);
}

#[test]
fn one_horizon_alone_is_never_refused() {
    // The defaults are Np = 5, Nc = 1; an unset Np is at least Nc.
    for (section, np, nc) in [
        ("control_horizon = 8", 8, 8),
        ("control_horizon = 3", 5, 3),
        ("prediction_horizon = 2", 2, 1),
        ("prediction_horizon = 12", 12, 1),
    ] {
        let text = format!("{RECTANGLE}\n[controller]\n{section}\n");
        let s = Scenario::from_str(&text, "one.toml").unwrap_or_else(|e| panic!("{section}: {e}"));
        let c = &s.controller;
        assert_eq!(
            (c.prediction_horizon, c.control_horizon),
            (np, nc),
            "{section}"
        );
    }
}

#[test]
fn nonsense_horizons_and_times_are_refused() {
    let with = |section: &str| message(&format!("{RECTANGLE}\n{section}\n"));
    assert_contains(
        &with("[controller]\nprediction_horizon = 5\ncontrol_horizon = 6"),
        &[
            "`controller.control_horizon`",
            "cannot exceed the prediction horizon",
        ],
    );
    assert_contains(
        &with("[controller]\nprediction_horizon = 0"),
        &["`controller.prediction_horizon`", "at least 1"],
    );
    assert_contains(
        &with("[controller]\ncontrol_horizon = 0"),
        &["`controller.control_horizon`"],
    );
    assert_contains(
        &with("[controller]\nprediction_horizon = -3"),
        &["invalid value", "prediction_horizon"],
    );
    assert_contains(
        &with("[controller]\nsample_time = 0"),
        &["`controller.sample_time`", "positive"],
    );
    assert_contains(
        &with("[controller]\nprediction_substeps = 0"),
        &["`controller.prediction_substeps`"],
    );
    assert_contains(
        &with("[controller]\nmax_iterations = 0"),
        &["`controller.max_iterations`"],
    );
    assert_contains(
        &with("[controller]\nkkt_tolerance = 0.0"),
        &["`controller.kkt_tolerance`", "positive"],
    );
    assert_contains(
        &with("[controller]\nobjective_tolerance = -1e-9"),
        &["`controller.objective_tolerance`", "non-negative"],
    );
    assert_contains(
        &with("[controller]\nhessian = \"newton\""),
        &["unknown variant", "newton", "line"],
    );
    assert_contains(
        &with("[controller]\nhessian = \"gauss-newton\""),
        &["`controller.hessian`", "no least-squares residuals"],
    );
    assert_contains(
        &with("[controller]\nhessian = \"bfgs\"\nformulation = \"multiple\""),
        &["`controller.hessian`", "\"bfgs\"", "controller.formulation"],
    );
    assert_contains(
        &with("[controller]\ndefect_pricing = \"per-stage\""),
        &[
            "`controller.defect_pricing`",
            "single shooting has no defects",
        ],
    );
    assert_contains(
        &with("[controller]\ndefect_pricing = \"by-stage\""),
        &[
            "unknown variant",
            "by-stage",
            "uniform",
            "per-stage",
            "line",
        ],
    );
    assert_contains(
        &with("[controller]\nconvexification = \"project\""),
        &[
            "unknown variant",
            "project",
            "auto",
            "clip",
            "mirror",
            "line",
        ],
    );
    assert_contains(
        &with("[controller]\niteration = \"fast\""),
        &["unknown variant", "fast", "sqp", "rti"],
    );
    // Without a Hessian of its own, each formulation runs its default.
    for (formulation, hessian) in [
        ("single", nmpc_core::HessianApproximation::DampedBfgs),
        ("multiple", nmpc_core::HessianApproximation::Exact),
    ] {
        let text = format!("{RECTANGLE}\n[controller]\nformulation = \"{formulation}\"\n");
        let s = Scenario::from_str(&text, "f.toml").unwrap();
        assert_eq!(s.controller.solver.hessian, None);
        assert_eq!(s.settings().hessian, hessian, "{formulation}");
        s.settings().validate().unwrap();
    }
    assert_contains(
        &with("[controller]\nq = -1"),
        &["`controller.q`", "non-negative"],
    );
    assert_contains(
        &with("[simulation]\nduration = -5"),
        &["`simulation.duration`", "positive"],
    );
    assert_contains(
        &with("[simulation]\nduration = 0.1"),
        &["`simulation.duration`", "shorter than one sample"],
    );
    assert_contains(
        &with("[simulation]\nplant_substeps = 0"),
        &["`simulation.plant_substeps`"],
    );
}

#[test]
fn other_invalid_values_are_refused() {
    let with = |section: &str| message(&format!("{RECTANGLE}\n{section}\n"));
    assert_contains(
        &with("[robot]\ngear_ratio = [0.01, 0.0, 0.1, 0.1]"),
        &["`robot.gear_ratio[1]`", "positive"],
    );
    assert_contains(
        &with("[plant]\nlink_masses = [2.0, 1.5, -1.0, 0.5]"),
        &["`plant.link_masses[2]`"],
    );
    assert_contains(
        &with("[robot]\nvelocity_limit_deg_s = -400"),
        &["`robot.velocity_limit_deg_s`", "-400"],
    );
    assert_contains(
        &with("[controller]\nclearance_constraint = true"),
        &[
            "`controller.clearance_constraint`",
            "minimum clearance in m",
        ],
    );
    assert_contains(
        &with("[controller]\npath_distance_range = [2.4, 0.0]"),
        &["`controller.path_distance_range`"],
    );
    assert_contains(
        &with("[start]\nq_deg = [0.0, 0.0, 0.0, nan]"),
        &["`start.q_deg`", "finite"],
    );
    assert_contains(
        &message(&RECTANGLE.replace("speed = 0.04", "speed = 0.0")),
        &["`path.speed`"],
    );
    assert_contains(
        &message(&RECTANGLE.replace("speed = 0.04", "speed = 0.04\nradius = 0.2")),
        &["`path.radius`", "not used by a path of kind \"polyline\""],
    );
    assert_contains(
        &message(&RECTANGLE.replace(
            "points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2], [0.6, 0.3, 0.6], [0.6, -0.3, 0.6]]\n",
            "",
        )),
        &["`path.points`", "missing"],
    );
    assert_contains(
        &message("name = \"\"\n[path]\nkind = \"circle\"\nspeed = 1.0\n"),
        &["`name`"],
    );
    let circle = "name = \"c\"\n[path]\nkind = \"circle\"\ncentre = [0.6, 0.0, 0.4]\nradius = -0.2\nnormal = [1.0, 0.0, 0.0]\nspeed = 0.04\n";
    assert_contains(&message(circle), &["`path.radius`", "negative radius"]);
    let circle = circle
        .replace("radius = -0.2", "radius = 0.2")
        .replace("[1.0, 0.0, 0.0]", "[0.0, 0.0, 0.0]");
    assert_contains(&message(&circle), &["`path.normal`"]);
}

#[test]
fn options_are_read() {
    let s = Scenario::from_str(
        &format!(
            "{RECTANGLE}\n[controller]\nclearance_constraint = 0.02\nscheduler = \"fuzzy\"\n[start]\nq_deg = [0.0, 90.0, -90.0, 0.0]\n\
             [[obstacles]]\ncentre = [0.3, 0.3, 0.1]\nradius = 0.05\nvelocity = [0.01, 0, 0]\n[robot]\nvelocity_limit_deg_s = 200\n"
        ),
        "ok.toml",
    )
    .unwrap();
    assert_eq!(s.controller.clearance_constraint, Some(0.02));
    assert_eq!(
        s.clearance_constraint().unwrap().unwrap().min_clearance(),
        0.02
    );
    assert_eq!(s.controller.scheduler, Some(SchedulerKind::FUZZY));
    assert_relative_eq!(
        s.start_q,
        SVector::<f64, 4>::new(0.0, 90f64.to_radians(), -90f64.to_radians(), 0.0)
    );
    assert_eq!(s.obstacles[0].velocity, Vector3::new(0.01, 0.0, 0.0));
    assert_relative_eq!(s.robot.velocity_limit, 200f64.to_radians());
    assert_relative_eq!(s.plant.velocity_limit, 200f64.to_radians());
}

#[test]
fn missing_file_names_the_file() {
    let err = Scenario::load("/nonexistent/dir/none.toml").unwrap_err();
    assert_contains(
        &err.to_string(),
        &["/nonexistent/dir/none.toml", "cannot read"],
    );
}

/// A scenario that sets every field.
const EVERY_FIELD: &str = r#"
name = "every-field"
[controller]
sample_time = 0.25
prediction_horizon = 8
control_horizon = 2
prediction_substeps = 4
scheduler = "fuzzy"
q = 9.0
r = 1.1
clearance_constraint = 0.01
path_distance_range = [0.0, 2.0]
obstacle_distance_range = [0.0, 1.0]
tracking_smoothing = 0.002
hessian = "exact"
iteration = "rti"
max_iterations = 7
kkt_tolerance = 1e-5
objective_tolerance = 1e-9
regularization = 1e-7
formulation = "multiple"
qp_method = "clarabel"
defect_pricing = "per-stage"
convexification = "clip"
[path]
kind = "polyline"
closed = false
points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2]]
speed = 0.05
[[obstacles]]
center = [0.3, 0.5, 0.8]
radius = 0.05
velocity = [0.0, 0.0, -0.01]
[start]
q_deg = [-26.5651, 70.9795, -69.9466, -69.9466]
[simulation]
duration = 20.0
plant_substeps = 40
[robot]
link_lengths = [0.3, 0.5, 0.4, 0.3]
link_masses = [2.0, 1.5, 1.0, 0.5]
base_inertia = 0.02
viscous_friction = 0.04
coulomb_friction = 0.01
friction_smoothing = 0.02
armature_resistance = [6.5, 6.5, 6.5, 6.5]
back_emf_constant = [0.7, 0.7, 0.7, 0.7]
torque_constant = [0.5, 0.5, 0.5, 0.5]
motor_damping = [0.0064, 0.0064, 0.0064, 0.0064]
motor_inertia = [0.2, 0.2, 0.2, 0.2]
gear_ratio = [0.01, 0.01, 0.1, 0.1]
voltage_limit = 20.0
velocity_limit_deg_s = 300.0
gravity = 9.8
[plant]
link_masses = [2.0, 1.6, 1.0, 0.5]
"#;

#[test]
fn every_field_loads_and_is_documented() {
    let s = Scenario::from_str(EVERY_FIELD, "every.toml").unwrap();
    assert_eq!(s.controller.prediction_horizon, 8);
    assert_eq!(
        s.controller.solver,
        crate::SolverConfig {
            hessian: Some(nmpc_core::HessianApproximation::Exact),
            mode: nmpc_core::IterationMode::RealTimeIteration,
            max_iterations: 7,
            kkt_tolerance: 1e-5,
            objective_tolerance: 1e-9,
            regularization: 1e-7,
            formulation: nmpc_core::Formulation::MultipleShooting,
            qp_method: nmpc_core::QpMethod::Clarabel,
            defect_pricing: nmpc_core::DefectPricing::PerStage,
            convexification: nmpc_core::Convexification::Clip,
        }
    );
    assert_eq!(
        s.settings().convexification,
        nmpc_core::Convexification::Clip
    );
    assert_eq!(
        s.settings().defect_pricing,
        nmpc_core::DefectPricing::PerStage
    );
    assert_eq!(s.controller.ranges.obstacle, [0.0, 1.0]);
    assert_eq!(s.simulation.plant_substeps, 40);
    assert_eq!(s.robot.voltage_limit, 20.0);
    assert_eq!(s.plant.voltage_limit, 20.0);
    assert_eq!(s.plant.link_masses[1], 1.6);
    assert_eq!(s.steps(), 80);
    let circle = "name = \"c\"\n[path]\nkind = \"circle\"\ncentre = [0.6, 0.0, 0.4]\nradius = 0.2\n\
                  normal = [1.0, 0.0, 0.0]\nstart_angle_deg = 30.0\nspeed = 0.04\n";
    Scenario::from_str(circle, "circle.toml").unwrap();

    let readme = std::fs::read_to_string(shipped("README.md")).unwrap();
    let mut keys = Vec::new();
    fn collect(table: &toml::Table, keys: &mut Vec<String>) {
        for (k, v) in table {
            keys.push(k.clone());
            match v {
                toml::Value::Table(t) => collect(t, keys),
                toml::Value::Array(a) => a
                    .iter()
                    .filter_map(|v| v.as_table())
                    .for_each(|t| collect(t, keys)),
                _ => {}
            }
        }
    }
    collect(&toml::from_str(EVERY_FIELD).unwrap(), &mut keys);
    collect(&toml::from_str(circle).unwrap(), &mut keys);
    for k in keys {
        let documented = readme.contains(&format!("| `{k}` "))
            || readme.contains(&format!("## `[{k}]`"))
            || readme.contains(&format!("`[{k}]`"))
            || readme.contains(&format!("`[[{k}]]`"));
        assert!(documented, "scenarios/README.md does not document `{k}`");
    }
}

#[test]
fn the_command_line_then_the_file_then_the_default_choose_the_schedulers() {
    const FIXED: SchedulerKind = SchedulerKind::Fixed;
    const FUZZY: SchedulerKind = SchedulerKind::FUZZY;
    let both = [FIXED, FUZZY];
    let unnamed = Scenario::load(shipped("obstacle-on-path.toml")).unwrap();
    assert_eq!(unnamed.schedulers_to_run(&[], &both), both);
    assert_eq!(unnamed.schedulers_to_run(&[FUZZY], &both), [FUZZY]);
    let fuzzy = Scenario::load(shipped("moving-obstacle.toml")).unwrap();
    assert_eq!(fuzzy.schedulers_to_run(&[], &both), [FUZZY]);
    assert_eq!(fuzzy.schedulers_to_run(&[FIXED], &both), [FIXED]);
    assert_eq!(fuzzy.schedulers_to_run(&both, &[]), both);
}
