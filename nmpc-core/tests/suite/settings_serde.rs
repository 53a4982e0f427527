//! The `serde` feature: settings read from TOML and JSON are validated,
//! unknown fields are refused by name, and what is written reads back.

use std::time::Duration;

use nmpc_core::{
    Convexification, DefectPricing, Error, Formulation, HessianApproximation, IterationMode,
    Settings, Softening,
};

#[test]
fn toml_with_every_kind_of_field_reads_as_written() {
    let text = r#"
prediction_horizon = 20
control_horizon = 5
formulation = "single"
hessian = "bfgs"
mode = "rti"
time_budget = 0.0025
memory_limit = 1048576
state_bound_softening = "hard"
constraint_softening = { soft = { penalty = 250.0 } }
"#;
    let s: Settings = toml::from_str(text).expect("valid settings");
    let mut expected = Settings::with_horizons(20, 5);
    expected.hessian = HessianApproximation::DampedBfgs;
    expected.mode = IterationMode::RealTimeIteration;
    expected.time_budget = Some(Duration::from_micros(2500));
    expected.memory_limit = 1 << 20;
    expected.state_bound_softening = Softening::Hard;
    expected.constraint_softening = Softening::Soft { penalty: 250.0 };
    assert_eq!(s, expected);

    // Written and read again, in both formats.
    let back: Settings = toml::from_str(&toml::to_string(&s).unwrap()).unwrap();
    assert_eq!(back, s);
    let json = serde_json::to_string(&s).unwrap();
    assert!(json.contains("\"time_budget\":0.0025"), "{json}");
    assert!(json.contains("\"hessian\":\"bfgs\""), "{json}");
    let back: Settings = serde_json::from_str(&json).unwrap();
    assert_eq!(back, s);
}

#[test]
fn defect_pricing_reads_by_name_and_needs_multiple_shooting() {
    let s: Settings =
        toml::from_str("formulation = \"multiple\"\ndefect_pricing = \"per-stage\"\n").unwrap();
    assert_eq!(s.defect_pricing, DefectPricing::PerStage);
    let json = serde_json::to_string(&s).unwrap();
    assert!(json.contains("\"defect_pricing\":\"per-stage\""), "{json}");
    assert_eq!(serde_json::from_str::<Settings>(&json).unwrap(), s);
    assert_eq!(Settings::default().defect_pricing, DefectPricing::Uniform);
    // Single shooting has no defects: the choice would be ignored.
    let err = toml::from_str::<Settings>("defect_pricing = \"per-stage\"\n").unwrap_err();
    assert!(err.to_string().contains("defect_pricing"), "{err}");
    let built = Settings::builder()
        .defect_pricing(DefectPricing::PerStage)
        .build();
    assert!(
        matches!(
            built,
            Err(Error::InvalidSetting {
                name: "defect_pricing",
                ..
            })
        ),
        "{built:?}"
    );
}

#[test]
fn missing_fields_take_their_defaults() {
    let s: Settings = toml::from_str("").unwrap();
    assert_eq!(s, Settings::default());
    let s: Settings = serde_json::from_str(r#"{"formulation": "multiple-shooting"}"#).unwrap();
    assert_eq!(s.formulation, Formulation::MultipleShooting);
    assert_eq!(s.hessian, HessianApproximation::Exact);
}

#[test]
fn a_missing_horizon_follows_the_other() {
    for (text, np, nc) in [
        ("prediction_horizon = 5", 5, 5),
        ("prediction_horizon = 30", 30, 30),
        ("control_horizon = 3", 10, 3),
        ("control_horizon = 25", 25, 25),
        ("", 10, 10),
    ] {
        let s: Settings = toml::from_str(text).unwrap_or_else(|e| panic!("{text}: {e}"));
        assert_eq!(
            (s.prediction_horizon, s.control_horizon),
            (np, nc),
            "{text}"
        );
    }
    let s: Settings = serde_json::from_str(r#"{"prediction_horizon": 4}"#).unwrap();
    assert_eq!((s.prediction_horizon, s.control_horizon), (4, 4));
    assert_eq!(s.state_bound_softening, Softening::Hard);
    // A zero given is refused by name, even with the other horizon missing.
    for (text, field) in [
        ("prediction_horizon = 0", "prediction_horizon"),
        ("control_horizon = 0", "control_horizon"),
        (
            "prediction_horizon = 4\ncontrol_horizon = 0",
            "control_horizon",
        ),
    ] {
        let err = toml::from_str::<Settings>(text).unwrap_err().to_string();
        assert!(
            err.contains(field) && err.contains("at least 1"),
            "{text}: {err}"
        );
    }
}

#[test]
fn unknown_fields_are_refused_by_name_with_their_line() {
    let err =
        toml::from_str::<Settings>("prediction_horizon = 4\nmax_iteration = 3\n").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("max_iteration"), "{msg}");
    assert!(msg.contains("line 2"), "{msg}");
    let err = serde_json::from_str::<Settings>(r#"{"hesian": "exact"}"#).unwrap_err();
    assert!(err.to_string().contains("hesian"), "{err}");
    let err = toml::from_str::<Settings>("constraint_softening = { soft = { price = 3.0 } }")
        .unwrap_err();
    assert!(err.to_string().contains("price"), "{err}");
}

#[test]
fn deserialised_settings_are_validated() {
    for (text, field) in [
        (
            "prediction_horizon = 4\ncontrol_horizon = 5",
            "control_horizon",
        ),
        ("kkt_tolerance = -1.0", "kkt_tolerance"),
        ("max_iterations = 0", "max_iterations"),
        (
            "state_bound_softening = { soft = { penalty = 0.0 } }",
            "state_bound_softening",
        ),
        ("time_budget = 0.0", "time_budget"),
        ("time_budget = -1.0", "time_budget"),
        ("formulation = \"multiple\"\nhessian = \"bfgs\"", "hessian"),
    ] {
        let err = toml::from_str::<Settings>(text).unwrap_err().to_string();
        assert!(err.contains(field), "{text}: {err}");
    }
    let err = toml::from_str::<Settings>("formulation = \"multiple\"\nhessian = \"gauss-newton\"")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("GaussNewton") && err.contains("MultipleShooting"),
        "{err}"
    );
}

#[test]
fn convexification_reads_by_name() {
    for (name, value) in [
        ("auto", Convexification::Auto),
        ("clip", Convexification::Clip),
        ("mirror", Convexification::Mirror),
    ] {
        let s: Settings = toml::from_str(&format!("convexification = \"{name}\"\n")).unwrap();
        assert_eq!(s.convexification, value);
        let json = serde_json::to_string(&s).unwrap();
        assert!(
            json.contains(&format!("\"convexification\":\"{name}\"")),
            "{json}"
        );
        assert_eq!(serde_json::from_str::<Settings>(&json).unwrap(), s);
    }
    assert_eq!(Settings::default().convexification, Convexification::Auto);
    let err = toml::from_str::<Settings>("convexification = \"project\"\n").unwrap_err();
    let text = err.to_string();
    for part in ["project", "clip", "mirror"] {
        assert!(text.contains(part), "{text}");
    }
}
