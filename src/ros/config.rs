//! `[node]` of the config: the ROS 2 node's settings (pacing, QoS, what its inputs may ask
//! for, the virtual accelerometer, the recorder), checked against the physics' ranges.

use crate::config::{
    check_range, show, whole_multiple, ConfigError, NumericsConfig, MAX_HARMONIC_AMPLITUDE,
    MAX_HARMONIC_ORDER,
};
use serde::{Deserialize, Serialize};

/// The ROS 2 node (`[node]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NodeConfig {
    pub name: String,
    pub namespace: String,
    pub chunk: f64,
    pub rate_factor: f64,
    pub duration: f64,
    pub localhost_only: bool,
    pub frame_id: String,
    pub status_window: f64,
    pub qos_depth: u32,
    pub signal_max_samples: u32,
    /// Rate of `/clock` in simulated time [Hz]; 0 = no `/clock`.
    #[serde(default = "default_clock_rate")]
    pub clock_rate: f64,
    pub limits: NodeLimits,
    pub imu: ImuConfig,
    pub record: RecordConfig,
}

fn default_clock_rate() -> f64 {
    100.0
}

/// What the node's inputs may ask for (`[node.limits]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NodeLimits {
    pub max_speed: f64,
    pub max_order: u32,
    pub max_amplitude: f64,
    pub max_harmonics: u32,
    pub min_wheel_radius: f64,
    pub max_wheel_radius: f64,
}

/// The virtual accelerometer and decimated outputs (`[node.imu]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    pub rate: f64,
    pub passband: f64,
    pub frame_id: String,
    pub contact_frame_id: String,
    pub gravity: f64,
    pub sensor: SensorConfig,
}

/// `[node.imu.sensor]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    pub enabled: bool,
    pub noise_density: f64,
    pub bandwidth: f64,
    pub range: f64,
    pub resolution: f64,
    pub seed: u64,
}

/// `[node.record]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    pub enabled: bool,
    pub directory: String,
    pub name: String,
    pub chunk_size: u64,
    pub flush_interval: f64,
    pub split_size: u64,
    pub split_duration: f64,
    pub compression_level: i32,
    pub compression_threads: u32,
    /// fsync at every commit.
    #[serde(default)]
    pub fsync: bool,
}

impl RecordConfig {
    /// How the bag is written (rosbag2's metadata names the `jazzy` distribution).
    pub fn bag_options(&self) -> crate::record::BagOptions {
        crate::record::BagOptions {
            chunk_size: self.chunk_size,
            compression_level: self.compression_level,
            compression_threads: self.compression_threads,
            flush_interval: self.flush_interval,
            split_size: self.split_size,
            split_duration: self.split_duration,
            ros_distro: "jazzy".into(),
            fsync: self.fsync,
        }
    }
}

impl NodeConfig {
    /// Samples per chunk and IMU decimation factor, checked against the sample rate.
    pub fn validate(&self, numerics: &NumericsConfig) -> Result<(), ConfigError> {
        let fs = numerics.sample_rate;
        check_range("node.chunk", self.chunk, 1e-3, 1.0)?;
        whole_multiple(
            "node.chunk",
            self.chunk * fs,
            "numerics.sample_rate * node.chunk",
        )?;
        // 0 (as fast as possible) or a pace the wall clock can keep count of.
        if self.rate_factor != 0.0 {
            check_range("node.rate_factor", self.rate_factor, 1e-3, 1000.0).map_err(|_| {
                ConfigError::OutOfRange {
                    key: "node.rate_factor".into(),
                    value: show(self.rate_factor),
                    range: "0 (as fast as possible) or [0.001, 1000]".into(),
                }
            })?;
        }
        check_range("node.duration", self.duration, 0.0, 1e7)?;
        if self.clock_rate != 0.0 {
            check_range("node.clock_rate", self.clock_rate, 1.0, fs).map_err(|_| {
                ConfigError::OutOfRange {
                    key: "node.clock_rate".into(),
                    value: show(self.clock_rate),
                    range: format!(
                        "0 (no /clock) or [1, numerics.sample_rate = {}] Hz",
                        show(fs)
                    ),
                }
            })?;
        }
        check_range("node.status_window", self.status_window, self.chunk, 60.0)?;
        check_range("node.qos_depth", self.qos_depth as f64, 1.0, 1000.0)?;
        check_range(
            "node.signal_max_samples",
            self.signal_max_samples as f64,
            16.0,
            1024.0,
        )?;
        if !self.namespace.starts_with('/') {
            return Err(ConfigError::Invalid {
                key: "node.namespace".into(),
                reason: format!("{:?} must start with '/'", self.namespace),
            });
        }
        let l = &self.limits;
        check_range(
            "node.limits.max_speed",
            l.max_speed,
            0.0,
            numerics.max_speed,
        )?;
        check_range(
            "node.limits.max_order",
            l.max_order as f64,
            1.0,
            MAX_HARMONIC_ORDER as f64,
        )?;
        check_range(
            "node.limits.max_amplitude",
            l.max_amplitude,
            0.0,
            MAX_HARMONIC_AMPLITUDE,
        )?;
        check_range(
            "node.limits.max_harmonics",
            l.max_harmonics as f64,
            1.0,
            1000.0,
        )?;
        check_range(
            "node.limits.min_wheel_radius",
            l.min_wheel_radius,
            crate::engine::WHEEL_RADIUS_RANGE.0,
            crate::engine::WHEEL_RADIUS_RANGE.1,
        )?;
        check_range(
            "node.limits.max_wheel_radius",
            l.max_wheel_radius,
            l.min_wheel_radius,
            crate::engine::WHEEL_RADIUS_RANGE.1,
        )?;
        let imu = &self.imu;
        check_range("node.imu.rate", imu.rate, 1.0, fs / 2.0)?;
        whole_multiple(
            "node.imu.rate",
            fs / imu.rate,
            "numerics.sample_rate / node.imu.rate",
        )?;
        check_range("node.imu.passband", imu.passband, 0.05, 0.49)?;
        check_range("node.imu.gravity", imu.gravity, 0.0, 100.0)?;
        let s = &imu.sensor;
        check_range("node.imu.sensor.noise_density", s.noise_density, 0.0, 100.0)?;
        check_range("node.imu.sensor.bandwidth", s.bandwidth, 0.0, 1e6)?;
        check_range("node.imu.sensor.range", s.range, 0.0, 1e6)?;
        check_range("node.imu.sensor.resolution", s.resolution, 0.0, 100.0)?;
        let r = &self.record;
        check_range("node.record.chunk_size", r.chunk_size as f64, 1024.0, 1e9)?;
        check_range("node.record.flush_interval", r.flush_interval, 0.01, 3600.0)?;
        check_range("node.record.split_duration", r.split_duration, 0.0, 1e7)?;
        check_range(
            "node.record.compression_threads",
            r.compression_threads as f64,
            0.0,
            64.0,
        )?;
        check_range(
            "node.record.compression_level",
            r.compression_level as f64,
            -7.0,
            19.0,
        )?;
        if r.name.contains('/') {
            return Err(ConfigError::Invalid {
                key: "node.record.name".into(),
                reason: format!("{:?} must be a plain directory name", r.name),
            });
        }
        Ok(())
    }
}
