//! Wheel flats, rail roughness and rail defects: the Green's-matrix solver against the
//! independent FE oracle, convergence, what published results and the spectra's definitions
//! say, and the start without an artificial impact.

mod common;
use common::{max_abs_difference, run_one};
use std::sync::Arc;
use wheelrail::config::Config;
use wheelrail::contact::ContactFilter;
use wheelrail::engine::finite_element::FiniteElementSettings;
use wheelrail::engine::{Chunk, Model, SolverKind};
use wheelrail::excitation::profile::filter_response;
use wheelrail::excitation::roughness::{
    realise, third_octave_levels, ISO3095_LIMIT, REALISATION_SPACING,
};
use wheelrail::excitation::{
    sagitta, Excitation, Flat, FlatShape, RailDefect, RailDefectKind, RoughnessSpec, Spectrum,
    WheelDefects,
};
use wheelrail::track::RailGreenGrid;

fn flat(length: f64, depth: f64, shape: FlatShape) -> Excitation {
    Excitation {
        wheel: WheelDefects {
            flats: vec![Flat {
                length,
                depth,
                start: 0.3,
                shape,
            }],
            ..Default::default()
        },
        ..Default::default()
    }
}

/// Figures over the samples after `from` seconds.
#[derive(Debug)]
struct Figures {
    max: f64,
    min: f64,
    loss: f64,
    acc_max: f64,
    acc_min: f64,
}

fn figures(c: &Chunk, from: f64) -> Figures {
    let first = (from * c.sample_rate) as usize;
    let q = &c.force[first..];
    let a = &c.axle_box_acceleration[first..];
    assert!(q.iter().all(|v| v.is_finite() && *v >= 0.0));
    Figures {
        max: q.iter().copied().fold(f64::MIN, f64::max),
        min: q.iter().copied().fold(f64::MAX, f64::min),
        loss: c.in_contact[first..].iter().filter(|x| !**x).count() as f64 / q.len() as f64,
        acc_max: a.iter().copied().fold(f64::MIN, f64::max),
        acc_min: a.iter().copied().fold(f64::MAX, f64::min),
    }
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol * b.abs(),
        "{what}: {a} vs {b} ({:+.2} %)",
        100.0 * (a / b - 1.0)
    );
}

fn model() -> Model {
    let mut m = Model::from_config(&Config::paper_default());
    // A short fade-in keeps the FE runs short; both solvers see the same one.
    m.preroll = 0.1;
    m
}

/// GM vs FE (48 elements per bay) within 3 % on peak and minimum force, contact-loss
/// fraction and axle-box extremes: a rounded flat at 20 m/s (no loss of contact) and 40 m/s
/// (loss of contact), a new flat, and a rail with a dipped joint and ISO 3095 roughness.
#[test]
fn greens_matrix_agrees_with_the_fe_oracle_on_defects() {
    let m = model();
    let grid = Arc::new(RailGreenGrid::build(&m.track, m.numerics).unwrap());
    let fe = SolverKind::FiniteElement(FiniteElementSettings::default());
    let rail = Excitation {
        rail: wheelrail::excitation::RailIrregularity {
            roughness: vec![RoughnessSpec {
                spectrum: Spectrum::Iso3095,
                seed: 7,
                offset_db: 0.0,
            }],
            defects: vec![RailDefect {
                kind: RailDefectKind::Joint,
                position: 4.0,
                depth: 1.0e-3,
                length: 0.4,
            }],
            ..Default::default()
        },
        ..Default::default()
    };
    let new_flat = flat(
        0.05,
        sagitta(m.leading().wheel_radius, 0.05),
        FlatShape::New,
    );
    for (name, e, speed, duration) in [
        (
            "rounded flat 20 m/s",
            flat(0.05, 0.3e-3, FlatShape::Rounded),
            20.0,
            0.35,
        ),
        (
            "rounded flat 40 m/s",
            flat(0.1, 1.0e-3, FlatShape::Rounded),
            40.0,
            0.2,
        ),
        ("new flat 20 m/s", new_flat, 20.0, 0.35),
        ("joint and roughness 30 m/s", rail, 30.0, 0.2),
    ] {
        let g = run_one(
            SolverKind::GreensMatrix,
            &m,
            &e,
            speed,
            duration,
            Some(grid.clone()),
        );
        let f = run_one(fe, &m, &e, speed, duration, None);
        let (g, f) = (figures(&g, 0.02), figures(&f, 0.02));
        eprintln!("{name}: GM {g:?}\n{name}: FE {f:?}");
        close(g.max, f.max, 0.03, &format!("{name}: peak force"));
        close(
            g.min.max(1e3),
            f.min.max(1e3),
            0.03,
            &format!("{name}: minimum force"),
        );
        close(g.acc_max, f.acc_max, 0.03, &format!("{name}: axle-box max"));
        close(g.acc_min, f.acc_min, 0.03, &format!("{name}: axle-box min"));
        if f.loss > 0.0 {
            close(g.loss, f.loss, 0.03, &format!("{name}: contact loss"));
        } else {
            assert_eq!(g.loss, 0.0, "{name}: contact loss");
        }
    }
}

/// Halving the time step and doubling the points per bay move a flat's peak force < 1 %.
#[test]
fn flat_impact_converges() {
    let base = model();
    let e = flat(0.05, 0.3e-3, FlatShape::Rounded);
    let peak = |m: &Model| {
        let c = run_one(SolverKind::GreensMatrix, m, &e, 20.0, 0.2, None);
        figures(&c, 0.02).max
    };
    let mut small = base.clone();
    small.numerics.max_speed = 25.0;
    let reference = peak(&small);
    let mut fine_time = small.clone();
    fine_time.numerics.sample_rate = 40_000.0;
    fine_time.numerics.band_limit = 20_000.0;
    let mut fine_grid = small.clone();
    fine_grid.numerics.points_per_bay = 96;
    for (name, m) in [
        ("time step / 2", fine_time),
        ("points per bay x 2", fine_grid),
    ] {
        let p = peak(&m);
        eprintln!("{name}: {p} vs {reference}");
        close(p, reference, 0.01, name);
    }
}

/// Published trends (Nielsen & Igeland 1995; the review of Alexandrou et al., Proc IMechE F
/// 2023): the impact of a rounded flat grows with its depth, and with speed over 10-30 m/s;
/// with loss of contact after the flat at the higher speeds.
#[test]
fn flat_impact_grows_with_depth_and_speed() {
    let m = model();
    let grid = Arc::new(RailGreenGrid::build(&m.track, m.numerics).unwrap());
    let run = |depth: f64, speed: f64| {
        let c = run_one(
            SolverKind::GreensMatrix,
            &m,
            &flat(0.1, depth, FlatShape::Rounded),
            speed,
            0.35,
            Some(grid.clone()),
        );
        figures(&c, 0.02)
    };
    let depths: Vec<Figures> = [0.25e-3, 0.5e-3, 1.0e-3]
        .iter()
        .map(|&d| run(d, 20.0))
        .collect();
    eprintln!("depth 0.25/0.5/1 mm at 20 m/s: {depths:?}");
    assert!(depths
        .windows(2)
        .all(|w| w[1].max > w[0].max && w[1].min <= w[0].min));
    let speeds: Vec<Figures> = [10.0, 20.0, 30.0].iter().map(|&v| run(1.0e-3, v)).collect();
    eprintln!("1 mm at 10/20/30 m/s: {speeds:?}");
    assert!(speeds.windows(2).all(|w| w[1].max > w[0].max));
    assert!(
        speeds[2].loss > 0.0,
        "contact loss after a 1 mm flat at 30 m/s"
    );
    assert!(speeds[2].max > 2.0 * m.leading().static_load);
}

/// A realisation of each spectrum has the spectrum's one-third-octave levels within 1 dB,
/// read back through the solver's lookup (linear interpolation) at a spacing of its own.
#[test]
fn roughness_realisation_reproduces_its_spectrum() {
    let iso = realise(
        &[RoughnessSpec {
            spectrum: Spectrum::Iso3095,
            seed: 3,
            offset_db: 0.0,
        }],
        &[1.0],
    );
    let spacing = 0.2e-3;
    let samples: Vec<f64> = (0..(200.0 / spacing) as usize)
        .map(|i| iso.value_at(13.7 + i as f64 * spacing))
        .collect();
    let centres: Vec<f64> = ISO3095_LIMIT.iter().map(|b| b.0 * 1e-2).collect();
    let levels = third_octave_levels(&samples, spacing, &centres, false);
    for (band, got) in ISO3095_LIMIT.iter().zip(&levels) {
        assert!(
            (got - band.1).abs() < 1.0,
            "{} cm: {got:.2} dB vs {} dB",
            band.0,
            band.1
        );
    }
    // German low-disturbance spectrum: its band levels follow from integrating the PSD.
    let german = realise(
        &[RoughnessSpec {
            spectrum: Spectrum::GermanLow,
            seed: 5,
            offset_db: 0.0,
        }],
        &[1.0],
    );
    // One whole period (262.144 m in 2^15 samples): no window needed.
    let spacing = 262.144 / 32768.0;
    let samples: Vec<f64> = (0..32768)
        .map(|i| german.value_at(i as f64 * spacing))
        .collect();
    let centres = [1.25, 2.0, 3.15, 5.0, 8.0, 12.5];
    let levels = third_octave_levels(&samples, spacing, &centres, true);
    for (&lambda, got) in centres.iter().zip(&levels) {
        let kc = 2.0 * std::f64::consts::PI / lambda;
        let (lo, hi) = (kc / 1.122_462, kc * 1.122_462);
        let steps = 2000;
        let power: f64 = (0..steps)
            .map(|i| {
                let k = lo + (hi - lo) * (i as f64 + 0.5) / steps as f64;
                Spectrum::GermanLow.psd(k) * (hi - lo) / steps as f64
            })
            .sum();
        let want = 10.0 * (power / 1e-12).log10();
        assert!(
            (got - want).abs() < 1.0,
            "{lambda} m: {got:.2} dB vs {want:.2} dB"
        );
    }
    // The same seed gives the same rail; another seed another one.
    assert_eq!(
        realise(
            &[RoughnessSpec {
                spectrum: Spectrum::Iso3095,
                seed: 3,
                offset_db: 0.0
            }],
            &[1.0]
        )
        .values[..100],
        iso.values[..100]
    );
}

/// The contact filter acts on a roughness realisation line by line, before its inverse FFT
/// (`realise` given the filter's weights): the same table as filtering the realised rail
/// (`SampledProfile::filtered`, the pressure-weighted sum over the patch) to 1e-12 of its
/// RMS; and the discrete filter keeps Remington's analytic response 2 J1(ka)/(ka) (J. Acoust.
/// Soc. Am. 81 (1987)) at its -3 dB point, ka = 1.616, to 0.5 % (measured 0.11 %).
#[test]
fn contact_filter_on_the_lines_equals_the_filter_on_the_table() {
    let model = Model::from_config(&Config::paper_default());
    let filter = model.leading().filter;
    let weights = filter.weights(REALISATION_SPACING);
    // The default patch (half-length about 6.6 mm) spans some 53 samples of 0.25 mm.
    assert!(weights.len() > 40, "{} weights", weights.len());
    let spec = [RoughnessSpec {
        spectrum: Spectrum::Iso3095,
        seed: 11,
        offset_db: 0.0,
    }];
    let on_lines = realise(&spec, &weights);
    let on_table = realise(&spec, &[1.0]).filtered(&weights);
    assert_eq!(on_lines.values.len(), on_table.values.len());
    let n = on_table.values.len() as f64;
    let rms = (on_table.values.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    let worst = max_abs_difference(&on_lines.values, &on_table.values);
    eprintln!(
        "filter on the lines vs on the table: {:.2e} of the RMS",
        worst / rms
    );
    assert!(worst <= 1e-12 * rms, "{worst} m, RMS {rms} m");
    let ContactFilter::Hertz { half_length } = filter else {
        panic!("the default contact filter is Hertz");
    };
    let k = 1.616 / half_length;
    let discrete = filter_response(&weights, k * REALISATION_SPACING);
    let analytic = filter.attenuation(k);
    eprintln!("response at ka = 1.616: discrete {discrete:.4}, analytic {analytic:.4}");
    assert!(
        (analytic - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-3,
        "{analytic}"
    );
    assert!(
        (discrete / analytic - 1.0).abs() < 5e-3,
        "{discrete} vs {analytic}"
    );
}

/// No artificial impact at the start: the first 0.1 s of the default case has the extremes of
/// the steady state (the excitation faded in during the pre-roll), within 0.5 %. Without a
/// pre-roll the first sample is the 200 kN spike of a defect appearing at full size.
#[test]
fn the_run_starts_without_an_artificial_impact() {
    let config = Config::paper_default();
    let m = Model::from_config(&config);
    let e = wheelrail::config::excitation_from_config(&config, None, None).unwrap();
    let grid = Arc::new(RailGreenGrid::build(&m.track, m.numerics).unwrap());
    let c = run_one(
        SolverKind::GreensMatrix,
        &m,
        &e,
        62.0,
        1.0,
        Some(grid.clone()),
    );
    let head = &c.force[..2000];
    let tail = &c.force[10_000..];
    let (hmax, tmax) = (
        head.iter().copied().fold(f64::MIN, f64::max),
        tail.iter().copied().fold(f64::MIN, f64::max),
    );
    close(
        hmax,
        tmax,
        0.005,
        "max force in the first 0.1 s vs steady state",
    );
    let mut abrupt = m.clone();
    abrupt.preroll = 0.0;
    let c = run_one(SolverKind::GreensMatrix, &abrupt, &e, 62.0, 0.1, Some(grid));
    assert!(c.force[0] > 2.5 * m.leading().static_load, "{}", c.force[0]);
}

/// A run streamed in blocks (what `simulate --json` does: only the channels the figures read
/// are kept) gives the figures and the defects' entries of the whole run, to the bit: a flat
/// on the leading wheelset of two and a joint, in blocks that split revolutions and impacts.
#[test]
fn a_streamed_run_has_the_figures_and_events_of_the_whole_run() {
    use wheelrail::analysis::{defect_events, summarize, RunAnalysis};
    use wheelrail::engine::{run_constant_speed, stream_constant_speed, EngineError};
    let model = Model::from_config(&Config::paper_default()).with_wheelsets(2, 2.5);
    let mut excitation = flat(0.05, 0.3e-3, FlatShape::Rounded);
    excitation.rail.defects.push(RailDefect {
        kind: RailDefectKind::Joint,
        position: 3.0,
        depth: 1e-3,
        length: 0.4,
    });
    // The flat on the leading wheelset only, the joint in the rail under both.
    let excitations = wheelrail::engine::excitations_for(2, &excitation, Some(0));
    let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
    let (speed, duration) = (40.0, 0.8);
    let run = |grid| {
        run_constant_speed(
            SolverKind::GreensMatrix,
            &model,
            &excitations,
            speed,
            duration,
            Some(grid),
        )
        .unwrap()
    };
    let whole = run(grid.clone());
    let mut streamed: Vec<RunAnalysis> = (1..=2).map(|k| RunAnalysis::new(k, 0)).collect();
    stream_constant_speed(
        SolverKind::GreensMatrix,
        &model,
        &excitations,
        speed,
        duration,
        Some(grid),
        777,
        |chunks| -> Result<(), EngineError> {
            for ((a, c), e) in streamed.iter_mut().zip(&chunks).zip(&excitations) {
                assert!(c.len() <= 777);
                a.append(c, e);
            }
            Ok(())
        },
    )
    .unwrap();
    for (k, (c, a)) in whole.iter().zip(&streamed).enumerate() {
        let events = defect_events(c, &excitations[k], k + 1, None);
        // The flat (0.3 m into the 2.88 m circumference) meets the rail at 0.3 + 2.88 k m,
        // k = 0..=11 within the 32 m of 0.8 s at 40 m/s; the joint at 3 m meets both wheels.
        assert_eq!(events.len(), if k == 0 { 13 } else { 1 }, "{events:?}");
        assert_eq!(a.defects.events, events, "wheelset {}", k + 1);
        let (s, t) = (
            summarize(c, 0.2, 4.8, false, 500.0).unwrap(),
            a.summarize(0.2, 4.8, false, 500.0).unwrap(),
        );
        assert_eq!(s, t, "wheelset {}", k + 1);
    }
}

/// A run analysed alongside its solve (`simulate --json`: each block's statistics and line
/// bins as it comes, on a second thread) has the figures of the run analysed after it (one
/// FFT of the kept channels) and of its whole signals, to 1e-9 relative on every figure
/// (the two differ by rounding only; the Python package holds its summary to the CLI's at
/// 1e-9 too), and the same defects' entries: a flat on the leading wheelset of two, a
/// joint, lines up to 500 Hz (116 a wheelset, under the alongside limit); and a case with
/// more lines than the limit falls back to the analysis after the solve, to the bit.
#[test]
fn figures_analysed_alongside_the_solve_are_those_analysed_after_it() {
    use wheelrail::cli::simulate::{run_case, CaseArgs, CaseRun, Keep, ALONGSIDE_MAX_LINES};
    let config = Config::paper_default();
    let case = |lines_up_to: f64| {
        CaseArgs {
            speed: Some(62.0),
            duration: Some(1.2),
            settle: Some(0.1),
            flat: vec!["0.05,0.3e-3,1.0".into()],
            joint: vec!["20.0,1e-3,0.4".into()],
            wheelsets: Some(2),
            lines_up_to,
            ..CaseArgs::default()
        }
        .resolve(&config)
        .unwrap()
    };
    let c = case(500.0);
    let grid = Arc::new(RailGreenGrid::build(&c.model.track, c.model.numerics).unwrap());
    let run = |keep| run_case(&c, Some(grid.clone()), keep).unwrap();
    let (alongside, after, signals) = (
        run(Keep::FiguresAlongside),
        run(Keep::Figures),
        run(Keep::Signals),
    );
    let json = |r: &CaseRun| serde_json::to_value(&r.summaries).unwrap();
    fn close(a: &serde_json::Value, b: &serde_json::Value, path: &str) {
        use serde_json::Value;
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                assert_eq!(x.len(), y.len(), "{path}");
                for (k, v) in x {
                    close(v, &y[k], &format!("{path}.{k}"));
                }
            }
            (Value::Array(x), Value::Array(y)) => {
                assert_eq!(x.len(), y.len(), "{path}");
                for (i, (u, v)) in x.iter().zip(y).enumerate() {
                    close(u, v, &format!("{path}[{i}]"));
                }
            }
            (Value::Number(x), Value::Number(y)) => {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                assert!(
                    (x - y).abs() <= 1e-9 * x.abs().max(y.abs()),
                    "{path}: {x} vs {y}"
                );
            }
            _ => assert_eq!(a, b, "{path}"),
        }
    }
    let lines = alongside.summaries[0].lines.len();
    assert!(lines > 100 && lines <= ALONGSIDE_MAX_LINES, "{lines}");
    close(&json(&alongside), &json(&after), "alongside vs after");
    assert_eq!(json(&after), json(&signals));
    assert_eq!(alongside.events, after.events);
    assert!(alongside.events.len() > 5, "{:?}", alongside.events);
    assert!(alongside.chunks.is_empty() && signals.chunks.len() == 2);
    // 1000 Hz: 232 lines a wheelset, more than the limit: analysed after the solve.
    let many = case(1000.0);
    let (a, b) = (
        run_case(&many, Some(grid.clone()), Keep::FiguresAlongside).unwrap(),
        run_case(&many, Some(grid), Keep::Figures).unwrap(),
    );
    assert!(a.summaries[0].lines.len() > ALONGSIDE_MAX_LINES);
    assert_eq!(json(&a), json(&b));
}
