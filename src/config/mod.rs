//! Model and run parameters: serde structs mirroring `config/default.toml`, the embedded default,
//! and validation that names the key, the value and the allowed range.

use serde::{Deserialize, Serialize};
use std::path::Path;

mod build;
pub use build::{contact_filter, excitation_from_config};

/// The default configuration (the paper's section-4 case), embedded in the binary.
pub const DEFAULT_TOML: &str = include_str!("../../config/default.toml");

/// `[node]` is the ROS 2 layer's schema; re-exported here, where the file is read.
pub use crate::ros::config::{ImuConfig, NodeConfig, NodeLimits, RecordConfig, SensorConfig};

/// Errors from reading or validating a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("config: {0}")]
    Parse(String),
    #[error("config: {key} = {value} is out of range: allowed {range}")]
    OutOfRange {
        key: String,
        value: String,
        range: String,
    },
    #[error("config: {key}: {reason}")]
    Invalid { key: String, reason: String },
    #[error("config: {0}")]
    Excitation(#[from] crate::excitation::ExcitationError),
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub wheelset: WheelsetConfig,
    pub track: TrackConfig,
    pub contact: ContactConfig,
    pub wheel: WheelConfig,
    #[serde(default)]
    pub excitation: ExcitationConfig,
    #[serde(default)]
    pub vehicle: VehicleConfig,
    pub run: RunConfig,
    pub numerics: NumericsConfig,
    pub node: NodeConfig,
}

/// `[vehicle]`: how many wheelsets of `[wheelset]` run on the rail, and the bogie frame.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// Wheelsets, the first leading.
    #[serde(default = "default_wheelsets")]
    pub wheelsets: usize,
    /// Distance between successive wheelsets [m].
    #[serde(default = "default_spacing")]
    pub spacing: f64,
    /// The wheelset (1-based) that carries the wheel defects of `[excitation]`; 0: all.
    #[serde(default)]
    pub defect_on: usize,
    #[serde(default)]
    pub bogie: BogieConfig,
    /// Wheelsets that differ from `[wheelset]`.
    #[serde(default)]
    pub overrides: Vec<AxleOverride>,
}

/// `[[vehicle.overrides]]`: wheelset `wheelset` (1-based) with its own static load or model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxleOverride {
    pub wheelset: usize,
    /// Static wheel load Q_0 [N].
    #[serde(default)]
    pub static_load: Option<f64>,
    /// Modal damping ratio of its bending modes [-].
    #[serde(default)]
    pub modal_damping: Option<f64>,
    /// A rigid wheelset (half mass only).
    #[serde(default)]
    pub rigid: bool,
}

fn default_wheelsets() -> usize {
    1
}

fn default_spacing() -> f64 {
    2.5
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            wheelsets: 1,
            spacing: 2.5,
            defect_on: 0,
            bogie: BogieConfig::default(),
            overrides: Vec::new(),
        }
    }
}

/// `[vehicle.bogie]`: half a bogie frame (one side) on the primary suspensions of its axle
/// boxes. Defaults: the passenger bogie of the Manchester benchmarks (Iwnicki, Vehicle System
/// Dynamics 31 suppl. (1999)): frame 2615 kg, pitch inertia 1476 kg m^2, primary vertical
/// suspension 1.22 MN/m and 4 kN s/m per axle box.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BogieConfig {
    #[serde(default)]
    pub enabled: bool,
    #[serde(default = "default_frame_mass")]
    pub mass: f64,
    #[serde(default = "default_frame_inertia")]
    pub pitch_inertia: f64,
    #[serde(default = "default_primary_stiffness")]
    pub primary_stiffness: f64,
    #[serde(default = "default_primary_damping")]
    pub primary_damping: f64,
}

fn default_frame_mass() -> f64 {
    0.5 * 2615.0
}

fn default_frame_inertia() -> f64 {
    0.5 * 1476.0
}

fn default_primary_stiffness() -> f64 {
    1.22e6
}

fn default_primary_damping() -> f64 {
    4.0e3
}

impl Default for BogieConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            mass: default_frame_mass(),
            pitch_inertia: default_frame_inertia(),
            primary_stiffness: default_primary_stiffness(),
            primary_damping: default_primary_damping(),
        }
    }
}

/// Most wheelsets on one rail.
pub const MAX_WHEELSETS: usize = 16;

impl VehicleConfig {
    /// Checks counts, spacing and the frame against the wheel radius (wheels may not touch).
    pub fn validate(&self, wheel_radius: f64) -> Result<(), ConfigError> {
        check_range(
            "vehicle.wheelsets",
            self.wheelsets as f64,
            1.0,
            MAX_WHEELSETS as f64,
        )?;
        check_range("vehicle.spacing", self.spacing, 2.0 * wheel_radius, 100.0)?;
        check_range(
            "vehicle.defect_on",
            self.defect_on as f64,
            0.0,
            self.wheelsets as f64,
        )?;
        for (i, o) in self.overrides.iter().enumerate() {
            let key = |k: &str| format!("vehicle.overrides[{i}].{k}");
            check_range(
                &key("wheelset"),
                o.wheelset as f64,
                1.0,
                self.wheelsets as f64,
            )?;
            if let Some(q) = o.static_load {
                positive(&key("static_load"), q, 1e7)?;
            }
            if let Some(z) = o.modal_damping {
                check_range(&key("modal_damping"), z, 0.0, 0.99)?;
            }
        }
        let b = &self.bogie;
        if b.enabled {
            if self.wheelsets < 2 {
                return Err(ConfigError::Invalid {
                    key: "vehicle.bogie.enabled".into(),
                    reason: format!(
                        "a bogie frame needs at least 2 wheelsets, vehicle.wheelsets = {}",
                        self.wheelsets
                    ),
                });
            }
            positive("vehicle.bogie.mass", b.mass, 1e5)?;
            positive("vehicle.bogie.pitch_inertia", b.pitch_inertia, 1e6)?;
            positive("vehicle.bogie.primary_stiffness", b.primary_stiffness, 1e9)?;
            check_range("vehicle.bogie.primary_damping", b.primary_damping, 0.0, 1e7)?;
        }
        Ok(())
    }
}

/// Table 1 of the paper, plus modal damping and the modal band.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WheelsetConfig {
    pub density: f64,
    pub youngs_modulus: f64,
    pub shear_modulus: f64,
    pub length: f64,
    pub mass_per_length: f64,
    pub area: f64,
    pub second_moment: f64,
    pub shear_coefficient: f64,
    pub static_load: f64,
    pub modal_damping: f64,
    pub mode_band: f64,
    pub bodies: Vec<BodyConfig>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    pub kind: BodyKind,
    pub position: f64,
    pub mass: f64,
    pub inertia: f64,
}

pub use crate::wheelset::BodyKind;

/// Table 2 of the paper.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrackConfig {
    pub rail: RailConfig,
    pub pad: PadConfig,
    pub sleeper: SleeperConfig,
    pub ballast: BallastConfig,
    pub subgrade: SubgradeConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RailConfig {
    pub mass_per_length: f64,
    pub area: f64,
    pub second_moment: f64,
    pub shear_coefficient: f64,
    pub foot_distance: f64,
    pub youngs_modulus: f64,
    pub shear_modulus: f64,
    pub density: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PadConfig {
    pub k_longitudinal: f64,
    pub k_vertical: f64,
    pub k_rotational: f64,
    pub c_longitudinal: f64,
    pub c_vertical: f64,
    pub c_rotational: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SleeperConfig {
    pub mass: f64,
    pub inertia: f64,
    pub spacing: f64,
    pub pad_height: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BallastConfig {
    pub k_longitudinal: f64,
    pub k_vertical: f64,
    pub k_rotational: f64,
    pub c_longitudinal: f64,
    pub c_vertical: f64,
    pub c_rotational: f64,
    pub mass: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SubgradeConfig {
    pub k_kelvin: f64,
    pub k_maxwell: f64,
    pub c_kelvin: f64,
    pub c_maxwell: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    pub hertz_constant: f64,
    /// Transverse radius of the rail crown [m] (with the wheel radius: the patch size).
    #[serde(default = "default_crown_radius")]
    pub rail_crown_radius: f64,
    /// Contact filter: `none` (point contact) or `hertz`.
    #[serde(default = "default_filter")]
    pub filter: FilterKind,
}

fn default_crown_radius() -> f64 {
    0.30
}

fn default_filter() -> FilterKind {
    FilterKind::Hertz
}

/// Which contact filter (see [`crate::contact::ContactFilter`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    /// Point contact: no filtering.
    None,
    /// Averaging over the Hertz patch, weighted by the contact pressure.
    Hertz,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WheelConfig {
    pub radius: f64,
}

/// Out-of-roundness of the wheel (harmonics, flats, a measured profile) and irregularity of
/// the rail.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExcitationConfig {
    #[serde(default)]
    pub harmonics: Vec<HarmonicConfig>,
    /// CSV file of (angle [rad], radius deviation [m]), interpolated in angle; relative paths
    /// are taken from the working directory.
    #[serde(default)]
    pub profile_csv: Option<String>,
    #[serde(default)]
    pub flats: Vec<FlatConfig>,
    #[serde(default)]
    pub rail: RailConfigExcitation,
}

/// `[[excitation.flats]]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FlatConfig {
    pub length: f64,
    /// 0 for a new flat: the chord's sagitta.
    pub depth: f64,
    #[serde(default)]
    pub start: f64,
    pub shape: crate::excitation::FlatShape,
}

impl FlatConfig {
    /// The flat on a wheel of radius `radius` (a new flat of depth 0 gets its sagitta).
    pub fn to_flat(&self, radius: f64) -> crate::excitation::Flat {
        let depth = if self.shape == crate::excitation::FlatShape::New && self.depth == 0.0 {
            crate::excitation::sagitta(radius, self.length)
        } else {
            self.depth
        };
        crate::excitation::Flat {
            length: self.length,
            depth,
            start: self.start,
            shape: self.shape,
        }
    }
}

/// `[excitation.rail]`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RailConfigExcitation {
    /// CSV file of (position [m], height [m]) with a header line.
    #[serde(default)]
    pub profile_csv: Option<String>,
    /// Repeat the measured profile with the period of its extent.
    #[serde(default)]
    pub profile_periodic: bool,
    #[serde(default)]
    pub roughness: Vec<RoughnessConfig>,
    #[serde(default)]
    pub defects: Vec<RailDefectConfig>,
}

/// `[[excitation.rail.roughness]]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RoughnessConfig {
    pub spectrum: crate::excitation::Spectrum,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub offset_db: f64,
}

impl RoughnessConfig {
    pub fn to_spec(&self) -> Result<crate::excitation::RoughnessSpec, ConfigError> {
        Ok(crate::excitation::RoughnessSpec {
            spectrum: self.spectrum,
            seed: self.seed,
            offset_db: self.offset_db,
        })
    }
}

/// `[[excitation.rail.defects]]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RailDefectConfig {
    pub kind: crate::excitation::RailDefectKind,
    pub position: f64,
    pub depth: f64,
    pub length: f64,
}

impl RailDefectConfig {
    pub fn to_defect(&self) -> crate::excitation::RailDefect {
        crate::excitation::RailDefect {
            kind: self.kind,
            position: self.position,
            depth: self.depth,
            length: self.length,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HarmonicConfig {
    pub order: u32,
    pub amplitude: f64,
    pub phase: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub speed: f64,
    pub duration: f64,
    pub settle_time: f64,
    pub max_acceleration: f64,
    /// Simulated time before t = 0 over which the excitation fades in [s].
    #[serde(default = "default_preroll")]
    pub preroll: f64,
}

fn default_preroll() -> f64 {
    0.5
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NumericsConfig {
    pub sample_rate: f64,
    pub band_limit: f64,
    pub frequency_step: f64,
    pub memory: f64,
    pub points_per_bay: usize,
    pub max_speed: f64,
    /// Green's matrices blended during a speed ramp are this far apart [m/s]; 0 = exact.
    #[serde(default = "default_ramp_speed_step")]
    pub ramp_speed_step: f64,
    /// Largest Green's function grid accepted [bytes] (checked before anything is built).
    #[serde(default = "default_grid_memory")]
    pub max_grid_memory: f64,
    /// The most recent part of `memory` applied tap by tap [s]; older taps act through nodes.
    #[serde(default = "default_full_rate_memory")]
    pub full_rate_memory: f64,
    /// Lags between the nodes of the older part of the memory (1 = every tap at full rate).
    #[serde(default = "default_tail_block")]
    pub tail_block: usize,
}

fn default_full_rate_memory() -> f64 {
    0.01
}

fn default_tail_block() -> usize {
    4
}

fn default_grid_memory() -> f64 {
    2.0e9
}

fn default_ramp_speed_step() -> f64 {
    0.25
}

pub use crate::range::show;

/// Checks `min <= value <= max` (and finiteness), naming the key on failure.
pub fn check_range(key: &str, value: f64, min: f64, max: f64) -> Result<(), ConfigError> {
    Ok(crate::range::check_range(key, value, min, max)?)
}

impl From<crate::range::OutOfRange> for ConfigError {
    fn from(e: crate::range::OutOfRange) -> Self {
        ConfigError::OutOfRange {
            key: e.key,
            value: e.value,
            range: e.range,
        }
    }
}

/// Checks that `value` is a whole number (>= 1), naming the key and the quantity.
pub(crate) fn whole_multiple(key: &str, value: f64, what: &str) -> Result<(), ConfigError> {
    if value >= 1.0 && (value - value.round()).abs() < 1e-9 * value.max(1.0) {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key: key.into(),
            reason: format!("{what} = {value} must be a whole number >= 1"),
        })
    }
}

/// What a steel-like beam section (axle or rail) may be: wide enough for any real one, narrow
/// enough that the transfer matrices and dispersion relations stay computable (measured: a
/// second moment of 1e-300 m^4, merely positive, made the wheelset's mode search run for
/// minutes).
struct SectionRanges {
    /// kg/m^3
    density: (f64, f64),
    /// Pa (Young's and shear moduli)
    modulus: (f64, f64),
    /// kg/m, the lower bound (the upper one is the section's own)
    min_mass_per_length: f64,
    /// m^2
    area: (f64, f64),
    /// m^4
    second_moment: (f64, f64),
}

const SECTION: SectionRanges = SectionRanges {
    density: (500.0, 5e4),
    modulus: (1e9, 1e13),
    min_mass_per_length: 1.0,
    area: (1e-5, 1.0),
    second_moment: (1e-9, 1.0),
};

fn positive(key: &str, value: f64, max: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 && value <= max {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            key: key.to_string(),
            value: show(value),
            range: format!("(0, {max}]"),
        })
    }
}

impl Config {
    /// The embedded default (the paper's case).
    pub fn paper_default() -> Self {
        Self::from_toml_str(DEFAULT_TOML).expect("embedded default config is valid")
    }

    /// Parses and validates a TOML text. Keys of `[node]` left out take the embedded defaults
    /// (the physics sections must be complete).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let parse = |t: &str| -> Result<toml::Table, ConfigError> {
            t.parse::<toml::Table>()
                .map_err(|e| ConfigError::Parse(e.to_string()))
        };
        let mut table = parse(text)?;
        let mut node = parse(DEFAULT_TOML)?
            .remove("node")
            .expect("the embedded default has [node]");
        if let Some(user) = table.remove("node") {
            merge(&mut node, user);
        }
        table.insert("node".into(), node);
        let config: Config = table
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Io {
            path: path.display().to_string(),
            error,
        })?;
        Self::from_toml_str(&text)
    }

    /// Physical and numerical plausibility of every value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let w = &self.wheelset;
        check_range(
            "wheelset.density",
            w.density,
            SECTION.density.0,
            SECTION.density.1,
        )?;
        check_range(
            "wheelset.youngs_modulus",
            w.youngs_modulus,
            SECTION.modulus.0,
            SECTION.modulus.1,
        )?;
        check_range(
            "wheelset.shear_modulus",
            w.shear_modulus,
            SECTION.modulus.0,
            SECTION.modulus.1,
        )?;
        check_range("wheelset.length", w.length, 0.5, 10.0)?;
        check_range(
            "wheelset.mass_per_length",
            w.mass_per_length,
            SECTION.min_mass_per_length,
            1e5,
        )?;
        check_range("wheelset.area", w.area, SECTION.area.0, SECTION.area.1)?;
        check_range(
            "wheelset.second_moment",
            w.second_moment,
            SECTION.second_moment.0,
            SECTION.second_moment.1,
        )?;
        check_range("wheelset.shear_coefficient", w.shear_coefficient, 0.01, 1.0)?;
        positive("wheelset.static_load", w.static_load, 1e7)?;
        check_range("wheelset.modal_damping", w.modal_damping, 0.0, 0.99)?;
        check_range("wheelset.mode_band", w.mode_band, 0.0, 1e5)?;
        if w.bodies.is_empty() {
            return Err(ConfigError::Invalid {
                key: "wheelset.bodies".into(),
                reason: "needs at least the two wheels".into(),
            });
        }
        for (i, b) in w.bodies.iter().enumerate() {
            check_range(
                &format!("wheelset.bodies[{i}].position"),
                b.position,
                0.0,
                w.length,
            )?;
            check_range(&format!("wheelset.bodies[{i}].mass"), b.mass, 0.0, 1e5)?;
            check_range(
                &format!("wheelset.bodies[{i}].inertia"),
                b.inertia,
                0.0,
                1e4,
            )?;
        }
        self.check_wheelset_symmetry()?;
        for kind in [BodyKind::Wheel, BodyKind::AxleBox] {
            let count = w.bodies.iter().filter(|b| b.kind == kind).count();
            if count != 2 {
                return Err(ConfigError::Invalid {
                    key: "wheelset.bodies".into(),
                    reason: format!("needs exactly two bodies of kind {kind:?}, found {count}"),
                });
            }
        }

        let r = &self.track.rail;
        check_range(
            "track.rail.mass_per_length",
            r.mass_per_length,
            SECTION.min_mass_per_length,
            1e4,
        )?;
        check_range("track.rail.area", r.area, SECTION.area.0, SECTION.area.1)?;
        check_range(
            "track.rail.second_moment",
            r.second_moment,
            SECTION.second_moment.0,
            SECTION.second_moment.1,
        )?;
        check_range(
            "track.rail.shear_coefficient",
            r.shear_coefficient,
            0.01,
            1.0,
        )?;
        check_range("track.rail.foot_distance", r.foot_distance, 0.0, 1.0)?;
        check_range(
            "track.rail.youngs_modulus",
            r.youngs_modulus,
            SECTION.modulus.0,
            SECTION.modulus.1,
        )?;
        check_range(
            "track.rail.shear_modulus",
            r.shear_modulus,
            SECTION.modulus.0,
            SECTION.modulus.1,
        )?;
        check_range(
            "track.rail.density",
            r.density,
            SECTION.density.0,
            SECTION.density.1,
        )?;
        let p = &self.track.pad;
        positive("track.pad.k_longitudinal", p.k_longitudinal, 1e12)?;
        positive("track.pad.k_vertical", p.k_vertical, 1e12)?;
        check_range("track.pad.k_rotational", p.k_rotational, 0.0, 1e12)?;
        check_range("track.pad.c_longitudinal", p.c_longitudinal, 0.0, 1e10)?;
        check_range("track.pad.c_vertical", p.c_vertical, 0.0, 1e10)?;
        check_range("track.pad.c_rotational", p.c_rotational, 0.0, 1e10)?;
        let s = &self.track.sleeper;
        positive("track.sleeper.mass", s.mass, 1e5)?;
        positive("track.sleeper.inertia", s.inertia, 1e4)?;
        check_range("track.sleeper.spacing", s.spacing, 0.05, 5.0)?;
        check_range("track.sleeper.pad_height", s.pad_height, 0.0, 1.0)?;
        let b = &self.track.ballast;
        positive("track.ballast.k_longitudinal", b.k_longitudinal, 1e12)?;
        positive("track.ballast.k_vertical", b.k_vertical, 1e12)?;
        positive("track.ballast.k_rotational", b.k_rotational, 1e12)?;
        check_range("track.ballast.c_longitudinal", b.c_longitudinal, 0.0, 1e10)?;
        check_range("track.ballast.c_vertical", b.c_vertical, 0.0, 1e10)?;
        check_range("track.ballast.c_rotational", b.c_rotational, 0.0, 1e10)?;
        positive("track.ballast.mass", b.mass, 1e6)?;
        let g = &self.track.subgrade;
        positive("track.subgrade.k_kelvin", g.k_kelvin, 1e12)?;
        // The Maxwell branch is a spring in series with a dashpot: without the spring its
        // node has no stiffness at all (a singular support); a zero dashpot removes the branch.
        positive("track.subgrade.k_maxwell", g.k_maxwell, 1e12)?;
        check_range("track.subgrade.c_kelvin", g.c_kelvin, 0.0, 1e10)?;
        check_range("track.subgrade.c_maxwell", g.c_maxwell, 0.0, 1e10)?;

        check_range(
            "contact.hertz_constant",
            self.contact.hertz_constant,
            1e8,
            1e13,
        )?;
        check_range(
            "wheel.radius",
            self.wheel.radius,
            crate::engine::WHEEL_RADIUS_RANGE.0,
            crate::engine::WHEEL_RADIUS_RANGE.1,
        )?;
        for (i, h) in self.excitation.harmonics.iter().enumerate() {
            check_harmonic(
                &format!("excitation.harmonics[{i}]"),
                h.order,
                h.amplitude,
                h.phase,
            )?;
        }
        let flats = crate::excitation::WheelDefects {
            flats: self
                .excitation
                .flats
                .iter()
                .map(|f| f.to_flat(self.wheel.radius))
                .collect(),
            ..Default::default()
        };
        let rail = crate::excitation::RailIrregularity {
            defects: self
                .excitation
                .rail
                .defects
                .iter()
                .map(|d| d.to_defect())
                .collect(),
            ..Default::default()
        };
        flats
            .validate(self.wheel.radius, "excitation.flats")
            .and_then(|()| rail.validate("excitation.rail.defects", "excitation.rail.roughness"))
            .map_err(|e| ConfigError::Invalid {
                key: "excitation".into(),
                reason: e.to_string(),
            })?;
        let (min, max) = crate::excitation::RoughnessSpec::OFFSET_DB_RANGE;
        for (i, r) in self.excitation.rail.roughness.iter().enumerate() {
            check_range(
                &format!("excitation.rail.roughness[{i}].offset_db"),
                r.offset_db,
                min,
                max,
            )?;
        }
        check_range(
            "contact.rail_crown_radius",
            self.contact.rail_crown_radius,
            0.01,
            10.0,
        )?;

        let n = &self.numerics;
        check_range("numerics.sample_rate", n.sample_rate, 1000.0, 200_000.0)?;
        check_range(
            "numerics.band_limit",
            n.band_limit,
            100.0,
            2.0 * n.sample_rate,
        )?;
        check_range("numerics.frequency_step", n.frequency_step, 0.1, 50.0)?;
        check_range("numerics.memory", n.memory, 1e-3, 0.5 / n.frequency_step)?;
        check_range(
            "numerics.points_per_bay",
            n.points_per_bay as f64,
            4.0,
            512.0,
        )?;
        check_range("numerics.max_speed", n.max_speed, 1.0, 150.0)?;
        check_range("numerics.max_grid_memory", n.max_grid_memory, 1e6, 1e12)?;
        let reach = self.vehicle.spacing * (self.vehicle.wheelsets.max(1) - 1) as f64;
        let bytes = crate::track::green::grid_memory_estimate(
            n.points_per_bay,
            self.track.sleeper.spacing,
            n.sample_rate,
            n.memory,
            n.max_speed,
            reach,
        );
        if bytes > n.max_grid_memory {
            return Err(ConfigError::Invalid {
                key: "numerics".into(),
                reason: format!(
                    "the Green's function grid would need {:.2} GB (points_per_bay = {}, memory = {} s at \
                     sample_rate = {} Hz, max_speed = {} m/s, {} wheelsets {} m apart), over \
                     numerics.max_grid_memory = {:.2} GB; lower those or raise the budget",
                    bytes / 1e9,
                    n.points_per_bay,
                    n.memory,
                    n.sample_rate,
                    n.max_speed,
                    self.vehicle.wheelsets,
                    self.vehicle.spacing,
                    n.max_grid_memory / 1e9
                ),
            });
        }
        check_range("numerics.ramp_speed_step", n.ramp_speed_step, 0.0, 5.0)?;
        check_range(
            "numerics.full_rate_memory",
            n.full_rate_memory,
            0.0,
            n.memory,
        )?;
        check_range("numerics.tail_block", n.tail_block as f64, 1.0, 64.0)?;

        self.vehicle.validate(self.wheel.radius)?;
        let run = &self.run;
        check_range("run.speed", run.speed, 0.0, n.max_speed)?;
        positive("run.duration", run.duration, 1e6)?;
        check_range("run.settle_time", run.settle_time, 0.0, run.duration)?;
        positive("run.max_acceleration", run.max_acceleration, 100.0)?;
        check_range("run.preroll", run.preroll, 0.0, 10.0)?;
        self.node.validate(n)?;
        Ok(())
    }

    /// The model uses symmetric modes only, so the wheelset must be symmetric about its middle.
    fn check_wheelset_symmetry(&self) -> Result<(), ConfigError> {
        let w = &self.wheelset;
        let mut positions: Vec<(f64, f64, f64, BodyKind)> = w
            .bodies
            .iter()
            .map(|b| (b.position, b.mass, b.inertia, b.kind))
            .collect();
        positions.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n = positions.len();
        for i in 0..n {
            let (p, m, j, kind) = positions[i];
            let (q, mq, jq, kind_q) = positions[n - 1 - i];
            let mirror = w.length - q;
            if (p - mirror).abs() > 1e-9 * w.length.max(1.0)
                || (m - mq).abs() > 1e-9 * m.max(1.0)
                || (j - jq).abs() > 1e-9 * j.max(1.0)
                || kind != kind_q
            {
                return Err(ConfigError::Invalid {
                    key: "wheelset.bodies".into(),
                    reason: format!(
                        "the body at {p} m has no mirror image (same kind, mass and inertia) at {mirror} m; \
                         the model keeps only symmetric modes and needs a symmetric wheelset"
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Overlays `user` on `base`, table by table (values of `user` win).
fn merge(base: &mut toml::Value, user: toml::Value) {
    match (base, user) {
        (toml::Value::Table(b), toml::Value::Table(u)) => {
            for (k, v) in u {
                match b.get_mut(&k) {
                    Some(existing) => merge(existing, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, u) => *b = u,
    }
}

pub use crate::excitation::{MAX_HARMONIC_AMPLITUDE, MAX_HARMONIC_ORDER};

/// A harmonic of the config, checked by the excitation's own rule.
pub fn check_harmonic(
    key: &str,
    order: u32,
    amplitude: f64,
    phase: f64,
) -> Result<(), ConfigError> {
    Ok(crate::excitation::check_harmonic(
        key, order, amplitude, phase,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_parses_and_validates() {
        let c = Config::paper_default();
        assert_eq!(c.wheelset.bodies.len(), 8);
        assert_eq!(c.track.sleeper.spacing, 0.6);
    }

    /// A user config may give only some `[node]` keys (or none): the rest are the embedded
    /// defaults; a misspelt key or a bad value is still refused by name.
    #[test]
    fn node_section_is_merged_over_the_defaults() {
        let physics = &DEFAULT_TOML[..DEFAULT_TOML.find("[node]").unwrap()];
        let c = Config::from_toml_str(physics).unwrap();
        assert_eq!(c.node, Config::paper_default().node);
        let c = Config::from_toml_str(&format!(
            "{physics}[node]\nnamespace = \"/train_3\"\n[node.imu]\nrate = 2000.0\n"
        ))
        .unwrap();
        assert_eq!(c.node.namespace, "/train_3");
        assert_eq!(c.node.imu.rate, 2000.0);
        assert_eq!(c.node.imu.frame_id, "axle_box");
        let err = Config::from_toml_str(&format!("{physics}[node]\nnamespce = \"/x\"\n"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("namespce"), "{err}");
        let err = Config::from_toml_str(&format!("{physics}[node]\nnamespace = \"x\"\n"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("node.namespace"), "{err}");
        let err = Config::from_toml_str(&format!("{physics}[node.imu]\nrate = 3000.0\n"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("node.imu.rate") && err.contains("6.66"),
            "{err}"
        );
    }

    #[test]
    fn unknown_key_is_refused_with_its_name() {
        let text = DEFAULT_TOML.replace("[contact]", "[contact]\nhertz_konstant = 1.0");
        let err = Config::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("hertz_konstant"), "{err}");
    }

    #[test]
    fn out_of_range_names_key_value_and_range() {
        let text = DEFAULT_TOML.replace("k_vertical = 280.0e6", "k_vertical = -280.0e6");
        let err = Config::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("track.pad.k_vertical"), "{err}");
        assert!(err.contains("-280000000"), "{err}");
        assert!(err.contains("(0, "), "{err}");
    }

    #[test]
    fn asymmetric_wheelset_is_refused() {
        let text = DEFAULT_TOML.replace("position = 1.25", "position = 1.20");
        let err = Config::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("wheelset.bodies"), "{err}");
    }
}
