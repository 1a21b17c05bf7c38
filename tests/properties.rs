//! Property tests over config values and input-message fields: whatever the value (NaN,
//! infinities, huge, negative, zero), reading it never panics, a refusal names what was
//! refused, and what is accepted is finite and within the documented limits.

use proptest::prelude::*;
use wheelrail::config::Config;
use wheelrail::engine::Model;
use wheelrail::ros::commands::{check_defect, check_rail, check_speed, check_wheel_defect};
use wheelrail::ros::msgs::{PolygonalDefect, RailIrregularity, WheelDefect};

const DEFAULT: &str = include_str!("../config/default.toml");

/// Every numeric scalar of the default config, as (dotted key, is an integer).
fn numeric_keys() -> Vec<(String, bool)> {
    fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<(String, bool)>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => walk(t, &key, out),
                toml::Value::Float(_) => out.push((key, false)),
                toml::Value::Integer(_) => out.push((key, true)),
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    walk(&toml::from_str(DEFAULT).unwrap(), "", &mut out);
    out
}

fn awkward_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(1e-300),
        Just(1e300),
        -1e6..1e6f64,
        -10.0..10.0f64,
        any::<f64>(),
    ]
}

fn with_value(key: &str, value: toml::Value) -> String {
    let mut doc: toml::Table = toml::from_str(DEFAULT).unwrap();
    let (path, last) = key.rsplit_once('.').unwrap();
    let mut table = &mut doc;
    for part in path.split('.') {
        table = table[part].as_table_mut().unwrap();
    }
    table.insert(last.into(), value);
    toml::to_string(&doc).unwrap()
}

proptest! {
    // 100 cases (a config case may build the wheelset's modes). A fixed seed keeps CI
    // repeatable; PROPTEST_RNG_SEED=<n> explores other cases.
    #![proptest_config(ProptestConfig {
        cases: 100,
        max_shrink_iters: 100,
        rng_seed: if std::env::var_os("PROPTEST_RNG_SEED").is_some() {
            ProptestConfig::default().rng_seed
        } else {
            proptest::test_runner::RngSeed::Fixed(20_261_215)
        },
        ..ProptestConfig::default()
    })]

    /// One config value changed: refused naming its key, or accepted and the model builds.
    #[test]
    fn any_config_value_is_refused_by_name_or_builds(
        index in 0usize..1000,
        x in awkward_f64(),
        i in prop_oneof![Just(0i64), Just(-1i64), Just(i64::MAX), any::<i64>(), 0i64..100],
    ) {
        let keys = numeric_keys();
        let (key, integer) = &keys[index % keys.len()];
        // A float is written as TOML writes it (nan, inf); an integer key gets an integer.
        let value = if *integer { toml::Value::Integer(i) } else { toml::Value::Float(x) };
        match Config::from_toml_str(&with_value(key, value.clone())) {
            Err(e) => {
                // The key itself, or (a check across keys) another key of its section.
                let leaf = key.rsplit('.').next().unwrap();
                let section = format!("{}.", key.split('.').next().unwrap());
                let text = e.to_string();
                prop_assert!(
                    text.contains(leaf) || text.contains(&section),
                    "{key} = {value}: {text}"
                );
            }
            Ok(config) => {
                let model = Model::from_config(&config);
                prop_assert!(model.axles.iter().all(|a| a.static_load.is_finite()));
            }
        }
    }

    #[test]
    fn any_speed_cmd_is_refused_or_within_limits(v in awkward_f64()) {
        let limits = Config::paper_default().node.limits;
        match check_speed(v, &limits) {
            Ok(s) => prop_assert!(s.is_finite() && (0.0..=limits.max_speed).contains(&s)),
            Err(e) => prop_assert!(e.to_string().contains("speed_cmd")),
        }
    }

    #[test]
    fn any_polygonal_defect_is_refused_by_field_or_within_limits(
        orders in prop::collection::vec(0u32..200, 0..5),
        amplitudes in prop::collection::vec(awkward_f64(), 0..5),
        phases in prop::collection::vec(awkward_f64(), 0..5),
        wheel_radius in awkward_f64(),
    ) {
        let limits = Config::paper_default().node.limits;
        let msg = PolygonalDefect { orders, amplitudes, phases, wheel_radius };
        match check_defect(&msg, &limits) {
            Ok(d) => {
                for h in &d.harmonics {
                    prop_assert!(h.order >= 1 && h.order <= limits.max_order);
                    prop_assert!(h.amplitude.is_finite() && h.amplitude.abs() <= limits.max_amplitude);
                    prop_assert!(h.phase.is_finite());
                }
            }
            Err(e) => prop_assert!(e.to_string().starts_with("defect"), "{e}"),
        }
    }

    #[test]
    fn any_wheel_defect_is_refused_by_field_or_accepted(
        lengths in prop::collection::vec(awkward_f64(), 0..3),
        depths in prop::collection::vec(awkward_f64(), 0..3),
        starts in prop::collection::vec(awkward_f64(), 0..3),
        shapes in prop::collection::vec(0u8..4, 0..3),
        profile in prop::collection::vec((awkward_f64(), awkward_f64()), 0..4),
    ) {
        let msg = WheelDefect {
            flat_lengths: lengths,
            flat_depths: depths,
            flat_starts: starts,
            flat_shapes: shapes,
            profile_angles: profile.iter().map(|p| p.0).collect(),
            profile_deviations: profile.iter().map(|p| p.1).collect(),
        };
        if let Err(e) = check_wheel_defect(&msg, 0.46) {
            prop_assert!(e.to_string().contains("wheel_defect"), "{e}");
        }
    }

    #[test]
    fn any_rail_irregularity_is_refused_by_field_or_accepted(
        defects in prop::collection::vec((0u8..6, awkward_f64(), awkward_f64(), awkward_f64()), 0..3),
        spectra in prop::collection::vec((prop_oneof![Just("iso3095"), Just("german-low"), Just("bogus")], any::<u64>(), awkward_f64()), 0..2),
        profile in prop::collection::vec((awkward_f64(), awkward_f64()), 0..4),
        periodic in any::<bool>(),
    ) {
        let msg = RailIrregularity {
            defect_kinds: defects.iter().map(|d| d.0).collect(),
            defect_positions: defects.iter().map(|d| d.1).collect(),
            defect_depths: defects.iter().map(|d| d.2).collect(),
            defect_lengths: defects.iter().map(|d| d.3).collect(),
            roughness_spectra: spectra.iter().map(|s| s.0.to_string()).collect(),
            roughness_seeds: spectra.iter().map(|s| s.1).collect(),
            roughness_offsets_db: spectra.iter().map(|s| s.2).collect(),
            profile_positions: profile.iter().map(|p| p.0).collect(),
            profile_heights: profile.iter().map(|p| p.1).collect(),
            profile_periodic: periodic,
        };
        if let Err(e) = check_rail(&msg) {
            prop_assert!(e.to_string().contains("rail_irregularity"), "{e}");
        }
    }
}
