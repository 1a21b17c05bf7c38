//! From the config to the physics: each model's constructor from its section of the config.
//! The physics modules know nothing of the config; this is where the two meet.

use super::{Config, ConfigError, FilterKind, NumericsConfig, TrackConfig, WheelsetConfig};
use crate::contact::{patch_half_length, ContactFilter, HertzContact};
use crate::engine::{Axle, BogieFrame, Model};
use crate::excitation::{Excitation, Harmonic, MeasuredRail, RailIrregularity, WheelDefects};
use crate::timoshenko::BeamSection;
use crate::track::green::GreenSettings;
use crate::track::{SupportModel, SupportParameters, Track};
use crate::wheelset::{Body, ModalWheelset, Wheelset};
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

impl Wheelset {
    pub fn from_config(c: &WheelsetConfig) -> Self {
        let axle = BeamSection {
            youngs_modulus: c.youngs_modulus,
            shear_modulus: c.shear_modulus,
            shear_coefficient: c.shear_coefficient,
            area: c.area,
            second_moment: c.second_moment,
            mass_per_length: c.mass_per_length,
            rotary_inertia: c.density * c.second_moment,
        };
        let mut bodies: Vec<Body> = c
            .bodies
            .iter()
            .map(|b| Body {
                kind: b.kind,
                position: b.position,
                mass: b.mass,
                inertia: b.inertia,
            })
            .collect();
        bodies.sort_by(|a, b| a.position.total_cmp(&b.position));
        Self {
            axle,
            length: c.length,
            bodies,
        }
    }
}

impl SupportParameters {
    pub fn from_config(t: &TrackConfig) -> Self {
        Self {
            foot_distance: t.rail.foot_distance,
            pad_k_longitudinal: t.pad.k_longitudinal,
            pad_k_vertical: t.pad.k_vertical,
            pad_k_rotational: t.pad.k_rotational,
            pad_c_longitudinal: t.pad.c_longitudinal,
            pad_c_vertical: t.pad.c_vertical,
            pad_c_rotational: t.pad.c_rotational,
            sleeper_mass: t.sleeper.mass,
            sleeper_inertia: t.sleeper.inertia,
            pad_height: t.sleeper.pad_height,
            ballast_k_longitudinal: t.ballast.k_longitudinal,
            ballast_k_vertical: t.ballast.k_vertical,
            ballast_k_rotational: t.ballast.k_rotational,
            ballast_c_longitudinal: t.ballast.c_longitudinal,
            ballast_c_vertical: t.ballast.c_vertical,
            ballast_c_rotational: t.ballast.c_rotational,
            ballast_mass: t.ballast.mass,
            subgrade_k_kelvin: t.subgrade.k_kelvin,
            subgrade_k_maxwell: t.subgrade.k_maxwell,
            subgrade_c_kelvin: t.subgrade.c_kelvin,
            subgrade_c_maxwell: t.subgrade.c_maxwell,
        }
    }
}

impl Track {
    pub fn from_config(t: &TrackConfig) -> Self {
        let r = &t.rail;
        Self {
            rail: BeamSection {
                youngs_modulus: r.youngs_modulus,
                shear_modulus: r.shear_modulus,
                shear_coefficient: r.shear_coefficient,
                area: r.area,
                second_moment: r.second_moment,
                mass_per_length: r.mass_per_length,
                rotary_inertia: r.density * r.second_moment,
            },
            spacing: t.sleeper.spacing,
            support: SupportModel::Ballasted(SupportParameters::from_config(t)),
        }
    }
}

impl GreenSettings {
    pub fn from_config(n: &NumericsConfig) -> Self {
        Self {
            sample_rate: n.sample_rate,
            band_limit: n.band_limit,
            frequency_step: n.frequency_step,
            memory: n.memory,
            points_per_bay: n.points_per_bay,
            max_speed: n.max_speed,
            ramp_speed_step: n.ramp_speed_step,
            reach: 0.0,
            full_rate_memory: n.full_rate_memory,
            tail_block: n.tail_block,
        }
    }
}

/// The modal wheelset of `ws`, computed once per (wheelset, damping, band) in this process:
/// the modes are the most expensive part of building a model (~15 ms of the ~20 ms), and
/// sweeps and datasets build many models of one wheelset. At most 64 are kept.
fn modal_wheelset(ws: &Wheelset, damping: f64, band_hz: f64) -> ModalWheelset {
    type Cache = Mutex<HashMap<String, ModalWheelset>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    // Debug prints floats so that they read back exactly: equal keys, equal inputs.
    let key = format!("{ws:?}|{damping:?}|{band_hz:?}");
    let cache = CACHE.get_or_init(Default::default);
    if let Some(m) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return m.clone();
    }
    let modal = ws.modal(damping, band_hz);
    let mut map = cache.lock().unwrap_or_else(|e| e.into_inner());
    if map.len() >= 64 {
        map.clear();
    }
    map.insert(key, modal.clone());
    modal
}

impl Model {
    pub fn from_config(c: &Config) -> Self {
        let ws = Wheelset::from_config(&c.wheelset);
        let axle = Axle {
            wheelset: modal_wheelset(&ws, c.wheelset.modal_damping, c.wheelset.mode_band),
            structure: Some(ws),
            wheel_radius: c.wheel.radius,
            static_load: c.wheelset.static_load,
            filter: contact_filter(c, c.contact.filter),
        };
        let n = c.vehicle.wheelsets;
        let spacing = c.vehicle.spacing;
        let mut numerics = GreenSettings::from_config(&c.numerics);
        numerics.reach = spacing * (n.max(1) - 1) as f64;
        let mut axles = vec![axle; n];
        for o in &c.vehicle.overrides {
            let a = &mut axles[o.wheelset - 1];
            if let Some(q) = o.static_load {
                a.static_load = q;
                a.filter = contact_filter_for(c, c.contact.filter, q);
            }
            if let Some(z) = o.modal_damping {
                a.wheelset.damping = z;
            }
            if o.rigid {
                a.wheelset = ModalWheelset::rigid(a.wheelset.half_mass);
                a.structure = None;
            }
        }
        Self {
            axles,
            spacing,
            bogie: c.vehicle.bogie.enabled.then_some(BogieFrame {
                mass: c.vehicle.bogie.mass,
                pitch_inertia: c.vehicle.bogie.pitch_inertia,
                stiffness: c.vehicle.bogie.primary_stiffness,
                damping: c.vehicle.bogie.primary_damping,
            }),
            track: Track::from_config(&c.track),
            contact: HertzContact {
                constant: c.contact.hertz_constant,
            },
            numerics,
            max_acceleration: c.run.max_acceleration,
            preroll: c.run.preroll,
        }
    }
}

/// The contact filter of a config: `kind` at the patch of the static load.
pub fn contact_filter(c: &Config, kind: FilterKind) -> ContactFilter {
    contact_filter_for(c, kind, c.wheelset.static_load)
}

/// The contact filter `kind` at the patch of the load `load` [N].
fn contact_filter_for(c: &Config, kind: FilterKind, load: f64) -> ContactFilter {
    match kind {
        FilterKind::None => ContactFilter::None,
        FilterKind::Hertz => ContactFilter::Hertz {
            half_length: patch_half_length(
                c.contact.hertz_constant,
                load,
                c.wheel.radius,
                c.contact.rail_crown_radius,
            ),
        },
    }
}

/// The excitation of a config. Measured profiles are read by the caller and passed as
/// samples: the wheel's (angle [rad], r - R0 [m]) and the rail's (position [m], height [m]).
pub fn excitation_from_config(
    c: &Config,
    wheel_profile: Option<&[(f64, f64)]>,
    rail_profile: Option<&[(f64, f64)]>,
) -> Result<Excitation, ConfigError> {
    let e = &c.excitation;
    let wheel = WheelDefects {
        harmonics: e
            .harmonics
            .iter()
            .map(|h| Harmonic {
                order: h.order,
                amplitude: h.amplitude,
                phase: h.phase,
            })
            .collect(),
        flats: e.flats.iter().map(|f| f.to_flat(c.wheel.radius)).collect(),
        measured: wheel_profile.map(<[_]>::to_vec),
    };
    wheel.validate(c.wheel.radius, "excitation.flats")?;
    let rail = RailIrregularity {
        measured: rail_profile.map(|s| MeasuredRail {
            samples: s.to_vec(),
            periodic: e.rail.profile_periodic,
        }),
        roughness: e
            .rail
            .roughness
            .iter()
            .map(|r| r.to_spec())
            .collect::<Result<_, _>>()?,
        defects: e.rail.defects.iter().map(|d| d.to_defect()).collect(),
    };
    rail.validate("excitation.rail.defects", "excitation.rail.roughness")?;
    Ok(Excitation { wheel, rail })
}
