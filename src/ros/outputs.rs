//! From solver chunks to the node's output messages (no ROS plumbing here): full-rate
//! `SignalChunk`s, the virtual accelerometer's `Imu` samples and the decimated contact force.
//!
//! Stamps: `start_ns + t * 1e9` with t the simulated time of the sample, so that at a rate
//! factor of 1 they follow the wall clock. The decimated outputs are stamped at the time they
//! represent: the anti-alias filter's linear-phase delay is taken off.

use super::msgs::{
    DefectEvent, Header, Imu, Quaternion, SignalChunk, Time, Vector3, Wrench, WrenchStamped,
};
use crate::analysis::DefectEvent as Event;
use crate::config::{NodeConfig, SensorConfig};
use crate::engine::Chunk;
use crate::sensor::{Accelerometer, Decimator, SensorSpec};

/// The sensor model of `[node.imu.sensor]` (None: an ideal accelerometer).
fn sensor_spec(s: &SensorConfig) -> Option<SensorSpec> {
    s.enabled.then_some(SensorSpec {
        noise_density: s.noise_density,
        bandwidth: s.bandwidth,
        range: s.range,
        resolution: s.resolution,
        seed: s.seed,
    })
}

/// Builds the messages of each chunk, keeping the filter states between chunks.
pub struct OutputBuilder {
    start_ns: i128,
    sample_rate: f64,
    frame_id: String,
    imu_frame_id: String,
    contact_frame_id: String,
    gravity: f64,
    max_samples: usize,
    accelerometer: Accelerometer,
    force_filter: Decimator,
    /// Variance of the accelerometer's output noise [(m/s^2)^2] (0: ideal sensor).
    noise_variance: f64,
    /// Decimated outputs produced so far (both decimators run in step).
    decimated: u64,
    /// Index of the first sample ever fed to the decimators.
    first_input: Option<u64>,
    chunk_index: u64,
    /// 1 = the leading wheelset.
    wheelset: u32,
    /// Revolution count of the last sample of the previous chunk.
    last_revolution: Option<i64>,
    acceleration_scratch: Vec<f64>,
    imu_values: Vec<f64>,
    force_values: Vec<f64>,
}

/// The messages of one chunk.
#[derive(Debug, Default)]
pub struct ChunkMessages {
    pub signals: Vec<SignalChunk>,
    pub imu: Vec<Imu>,
    pub contact_force: Vec<WrenchStamped>,
    /// Defects entering the contact, with the index of the sample at which they did.
    pub events: Vec<(u64, DefectEvent)>,
    /// For each `imu` / `contact_force` pair: the index of the newest solver sample it depends
    /// on (when a real filter would have it).
    pub decimated_ready: Vec<u64>,
}

impl OutputBuilder {
    /// For wheelset `wheelset` (1 = leading); `static_force` is the contact force of the static
    /// state (the filters start there).
    pub fn new(
        node: &NodeConfig,
        wheelset: u32,
        sample_rate: f64,
        static_force: f64,
        start_ns: i128,
    ) -> Self {
        let factor = (sample_rate / node.imu.rate).round() as usize;
        let accelerometer = Accelerometer::new(
            sample_rate,
            factor,
            node.imu.passband,
            node.imu.gravity,
            sensor_spec(&node.imu.sensor),
        );
        let sigma = accelerometer.output_noise_sigma(sample_rate);
        Self {
            start_ns,
            sample_rate,
            frame_id: node.frame_id.clone(),
            imu_frame_id: node.imu.frame_id.clone(),
            contact_frame_id: node.imu.contact_frame_id.clone(),
            gravity: node.imu.gravity,
            max_samples: node.signal_max_samples as usize,
            accelerometer,
            force_filter: Decimator::new(factor, node.imu.passband, static_force),
            noise_variance: sigma * sigma,
            decimated: 0,
            first_input: None,
            chunk_index: 0,
            wheelset,
            last_revolution: None,
            acceleration_scratch: Vec::new(),
            imu_values: Vec::new(),
            force_values: Vec::new(),
        }
    }

    /// Switches the accelerometer's sensor model in flight (`imu.sensor.*` parameters).
    pub fn set_sensor(&mut self, sensor: &SensorConfig) {
        self.accelerometer
            .set_spec(self.sample_rate, self.gravity, sensor_spec(sensor));
        let sigma = self.accelerometer.output_noise_sigma(self.sample_rate);
        self.noise_variance = sigma * sigma;
    }

    /// Stamp of a simulated time [s].
    pub fn stamp(&self, t: f64) -> Time {
        let ns = self.start_ns + (t * 1e9).round() as i128;
        Time::from_nanos(ns.max(0) as u64)
    }

    /// Simulated time of sample `index`.
    fn time(&self, index: f64) -> f64 {
        index / self.sample_rate
    }

    /// The messages of a chunk and of the defect events found in it.
    pub fn build(&mut self, chunk: &Chunk, events: &[Event]) -> ChunkMessages {
        let mut out = ChunkMessages::default();
        if chunk.is_empty() {
            return out;
        }
        self.signals(chunk, &mut out.signals);
        for e in events {
            let index = (e.time_s * self.sample_rate).round() as u64;
            out.events.push((
                index,
                DefectEvent {
                    header: Header {
                        stamp: self.stamp(e.time_s),
                        frame_id: self.frame_id.clone(),
                    },
                    wheelset: e.wheelset as u32,
                    kind: e.kind.to_string(),
                    id: e.id as u32,
                    position: e.position_m,
                    wheel_angle: e.wheel_angle_rad,
                    revolution: e.revolution,
                },
            ));
        }
        self.decimated_outputs(chunk, &mut out);
        self.chunk_index += 1;
        out
    }

    fn signals(&mut self, chunk: &Chunk, out: &mut Vec<SignalChunk>) {
        let n = chunk.len();
        let mut previous = self.last_revolution;
        let pulse: Vec<u8> = chunk
            .revolution
            .iter()
            .map(|&r| {
                let p = previous.is_some_and(|q| q != r);
                previous = Some(r);
                u8::from(p)
            })
            .collect();
        self.last_revolution = previous;
        let parts = n.div_ceil(self.max_samples);
        let per_part = n.div_ceil(parts);
        for start in (0..n).step_by(per_part) {
            let end = (start + per_part).min(n);
            let r = start..end;
            let dt = 1.0 / self.sample_rate;
            let span = (end - start) as f64 * dt;
            let acceleration = if end - start > 1 {
                (chunk.speed[end - 1] - chunk.speed[start]) / (span - dt)
            } else {
                0.0
            };
            out.push(SignalChunk {
                header: Header {
                    stamp: self.stamp(chunk.time(start)),
                    frame_id: self.frame_id.clone(),
                },
                chunk_index: self.chunk_index,
                wheelset: self.wheelset,
                first_sample_index: chunk.first_index + start as u64,
                sample_rate: self.sample_rate,
                speed: chunk.speed[start],
                acceleration,
                position: chunk.position[start],
                contact_force: chunk.force[r.clone()].to_vec(),
                wheel_displacement: chunk.wheel_displacement[r.clone()].to_vec(),
                rail_displacement: chunk.rail_displacement[r.clone()].to_vec(),
                deflection: chunk.deflection[r.clone()].to_vec(),
                in_contact: chunk.in_contact[r.clone()]
                    .iter()
                    .map(|&c| c as u8)
                    .collect(),
                axle_box_acceleration: chunk.axle_box_acceleration[r.clone()].to_vec(),
                wheel_angle: chunk.wheel_angle[r.clone()].to_vec(),
                revolution_pulse: pulse[r.clone()].to_vec(),
                wheel_irregularity: chunk.wheel_irregularity[r.clone()].to_vec(),
                rail_irregularity: chunk.rail_irregularity[r.clone()].to_vec(),
                wheel_defect: chunk.wheel_defect[r.clone()].to_vec(),
                rail_defect: chunk.rail_defect[r].to_vec(),
            });
        }
    }

    fn decimated_outputs(&mut self, chunk: &Chunk, out: &mut ChunkMessages) {
        let first_input = *self.first_input.get_or_insert(chunk.first_index);
        // Specific force along z up, as an accelerometer reads it: -a_down + g.
        self.acceleration_scratch.clear();
        self.acceleration_scratch.extend(
            chunk
                .axle_box_acceleration
                .iter()
                .map(|a| -a + self.gravity),
        );
        self.imu_values.clear();
        self.force_values.clear();
        self.accelerometer
            .process(&self.acceleration_scratch, &mut self.imu_values);
        self.force_filter
            .process(&chunk.force, &mut self.force_values);
        let factor = self.force_filter.factor() as f64;
        let delay = self.force_filter.delay() as f64;
        let mut covariance = [0.0; 9];
        covariance[8] = self.noise_variance;
        let unknown = {
            let mut c = [0.0; 9];
            c[0] = -1.0;
            c
        };
        for (a, q) in self.imu_values.iter().zip(&self.force_values) {
            let newest = first_input + self.decimated * factor as u64;
            out.decimated_ready.push(newest);
            let stamp = self.stamp(self.time(newest as f64 - delay));
            self.decimated += 1;
            out.imu.push(Imu {
                header: Header {
                    stamp,
                    frame_id: self.imu_frame_id.clone(),
                },
                orientation: Quaternion {
                    w: 1.0,
                    ..Default::default()
                },
                orientation_covariance: unknown,
                angular_velocity: Vector3::default(),
                angular_velocity_covariance: unknown,
                linear_acceleration: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: *a,
                },
                linear_acceleration_covariance: covariance,
            });
            out.contact_force.push(WrenchStamped {
                header: Header {
                    stamp,
                    frame_id: self.contact_frame_id.clone(),
                },
                wrench: Wrench {
                    force: Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: *q,
                    },
                    torque: Vector3::default(),
                },
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    /// A start time well after the epoch (the first decimated stamps lie before it).
    const START: i128 = 1_700_000_000_000_000_000;

    fn chunk(first: u64, n: usize, fs: f64) -> Chunk {
        let t = |i: usize| (first + i as u64) as f64 / fs;
        Chunk {
            first_index: first,
            sample_rate: fs,
            position: (0..n).map(|i| 62.0 * t(i)).collect(),
            speed: vec![62.0; n],
            force: (0..n)
                .map(|i| 70e3 + 1e3 * (2.0 * std::f64::consts::PI * 64.6 * t(i)).sin())
                .collect(),
            wheel_displacement: vec![1e-3; n],
            rail_displacement: vec![0.8e-3; n],
            deflection: vec![0.1e-3; n],
            in_contact: vec![true; n],
            axle_box_displacement: vec![0.0; n],
            axle_box_velocity: vec![0.0; n],
            axle_box_acceleration: vec![2.0; n],
            wheel_angle: vec![0.0; n],
            revolution: vec![0; n],
            wheel_irregularity: vec![0.0; n],
            rail_irregularity: vec![0.0; n],
            wheel_defect: vec![0; n],
            rail_defect: vec![0; n],
        }
    }

    #[test]
    fn signals_are_split_under_the_size_limit_without_gaps() {
        let c = Config::paper_default();
        let mut b = OutputBuilder::new(&c.node, 1, 20_000.0, 70e3, START);
        let m = b.build(&chunk(1, 1000, 20_000.0), &[]);
        assert_eq!(m.signals.len(), 2);
        assert_eq!(m.signals[0].first_sample_index, 1);
        assert_eq!(m.signals[1].first_sample_index, 501);
        assert!(m.signals.iter().all(|s| s.contact_force.len() == 500));
        let bytes = crate::ros::msgs::to_cdr(&m.signals[0]).len();
        // Well under the 64 KiB a Fast DDS reader takes without fragment trouble.
        assert!(bytes < 40 * 1024, "{bytes} bytes");
        // 20 kHz -> 1 kHz: 50 IMU samples per 50 ms chunk, stamps 1 ms apart.
        assert_eq!(m.imu.len(), 50);
        let d = m.imu[1].header.stamp.nanos() as i64 - m.imu[0].header.stamp.nanos() as i64;
        assert_eq!(d, 1_000_000);
        assert_eq!(m.imu[0].orientation_covariance[0], -1.0);
        let m2 = b.build(&chunk(1001, 1000, 20_000.0), &[]);
        // Downward 2 m/s^2 reads as g - 2 along z up (once the filter has forgotten the start).
        let z = m2.imu[49].linear_acceleration.z;
        assert!((z - (c.node.imu.gravity - 2.0)).abs() < 1e-9, "{z}");
        assert_eq!(m2.signals[0].chunk_index, 1);
        assert_eq!(m2.signals[0].first_sample_index, 1001);
        let gap = m2.imu[0].header.stamp.nanos() - m.imu[49].header.stamp.nanos();
        assert_eq!(gap, 1_000_000);
    }

    #[test]
    fn sensor_model_adds_the_noise_its_covariance_states() {
        // Constant true acceleration: the IMU's spread is the sensor noise alone, and the
        // covariance it reports (zz) is that noise's variance.
        let mut c = Config::paper_default();
        c.node.imu.sensor.enabled = true;
        c.node.imu.sensor.resolution = 0.0;
        let mut b = OutputBuilder::new(&c.node, 1, 20_000.0, 70e3, START);
        let mut z = Vec::new();
        let mut covariance = 0.0;
        for k in 0..40u64 {
            let m = b.build(&chunk(1 + k * 1000, 1000, 20_000.0), &[]);
            covariance = m.imu[0].linear_acceleration_covariance[8];
            z.extend(
                m.imu
                    .iter()
                    .skip(if k == 0 { 30 } else { 0 })
                    .map(|i| i.linear_acceleration.z),
            );
        }
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / z.len() as f64;
        // 3e-3 m/s^2/sqrt(Hz) over ~450 Hz: sigma ~ 0.064 m/s^2.
        assert!(
            (covariance.sqrt() - 0.064).abs() < 0.005,
            "{}",
            covariance.sqrt()
        );
        assert!(
            (var / covariance - 1.0).abs() < 0.1,
            "{var} vs {covariance}"
        );
        assert!((mean - (c.node.imu.gravity - 2.0)).abs() < 0.01, "{mean}");
    }

    #[test]
    fn decimated_force_keeps_its_phase() {
        // The 64.6 Hz force line comes out at the stamped times with its amplitude (the
        // filter's delay is compensated in the stamps).
        let c = Config::paper_default();
        let fs = 20_000.0;
        let mut b = OutputBuilder::new(&c.node, 1, fs, 70e3, START);
        let mut wrenches = Vec::new();
        for k in 0..20u64 {
            wrenches.extend(b.build(&chunk(1 + k * 1000, 1000, fs), &[]).contact_force);
        }
        for w in wrenches.iter().skip(100) {
            let t = (w.header.stamp.nanos() as i128 - START) as f64 * 1e-9;
            let expected = 70e3 + 1e3 * (2.0 * std::f64::consts::PI * 64.6 * t).sin();
            assert!((w.wrench.force.z - expected).abs() < 2.0, "t {t}");
        }
    }
}
