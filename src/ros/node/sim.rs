//! Everything the running node owns, and what it does between two chunks: the inputs it
//! takes, checks and forwards to the solver, the outputs it publishes and records.

use super::control::Control;
use super::io::{record, record_input, Input, Output};
use super::recorder::Recorder;
use super::solver_thread::Command;
use super::status_line::clear_line;
use super::system::now_ns;
use crate::config::Config;
use crate::record::TopicId;
use crate::ros::commands::{check_defect, check_rail, check_speed, check_wheel_defect};
use crate::ros::msgs::{
    append_cdr, Clock, DefectEvent, Float64, Imu, Interface, Log, PolygonalDefect,
    RailIrregularity as RailMsg, SignalChunk, SimulationStatus, Time, WheelDefect, WrenchStamped,
};
use ros2_client::{MessageInfo, Node};

/// Everything the running node owns.
/// Fields drop in declaration order: the publishers and subscriptions before the node, as
/// RustDDS wants for a clean shutdown.
pub(super) struct Sim<'a> {
    pub config: &'a Config,
    pub bag: Option<Recorder>,
    pub signals: Output<SignalChunk>,
    /// Per wheelset, leading first.
    pub imu: Vec<Output<Imu>>,
    pub contact_force: Vec<Output<WrenchStamped>>,
    pub speed: Output<Float64>,
    pub status: Output<SimulationStatus>,
    pub rosout_recorded: Option<TopicId>,
    pub speed_cmd: Input<Float64>,
    /// With the wheelset each reaches (None: all).
    pub defect: Vec<(Option<usize>, Input<PolygonalDefect>)>,
    pub wheel_defect: Vec<(Option<usize>, Input<WheelDefect>)>,
    pub rail_irregularity: Input<RailMsg>,
    pub defect_events: Output<DefectEvent>,
    /// `/clock` (None: turned off).
    pub clock: Option<Output<Clock>>,
    pub control: Control,
    pub diagnostics_recorded: Option<TopicId>,
    /// False with `--log-level error` or above.
    pub log_warnings: bool,
    /// A bag was asked for (if `bag` is None all the same, a write failed and recording stopped).
    pub recording_wanted: bool,
    pub node: Node,
    pub counts: PublishCounts,
    pub accepted: u64,
    pub refused: u64,
}

impl Sim<'_> {
    /// Records `message` and hands it to DDS, unless no subscription is matched to the
    /// topic: then DDS has nobody to deliver it to (the writers are volatile, so a reader
    /// that matches later gets nothing written before either) and the serialisation and the
    /// writer's bookkeeping are skipped, as rclcpp nodes do with `get_subscription_count`.
    fn emit<M: Interface + Clone + 'static>(
        bag: &mut Option<Recorder>,
        node: &Node,
        output: &Output<M>,
        message: M,
        counts: &mut PublishCounts,
    ) {
        if output.recorded.is_some() {
            let t = now_ns();
            record(bag, output.recorded, t, t, |out| message.write_cdr(out));
        }
        counts.published += 1;
        if !output.has_subscriber(node) {
            counts.unsubscribed += 1;
        } else if output.publisher.publish(message).is_err() {
            counts.errors += 1;
        }
    }

    /// A warning on stderr, on /rosout and in the bag.
    pub fn warn(&mut self, text: &str) {
        if !self.log_warnings {
            return;
        }
        eprintln!("{}warning: {text}", clear_line());
        let handle = self.node.logging_handle();
        ros2_client::rosout!(handle, ros2_client::ros2::LogLevel::Warn, "{}", text);
        if let Some(topic) = self.rosout_recorded {
            let t = now_ns();
            let log = Log {
                stamp: Time::from_nanos(t),
                level: 30,
                name: self.config.node.name.clone(),
                msg: text.to_string(),
                file: file!().into(),
                function: "wheel_rail_sim".into(),
                line: line!(),
            };
            record(&mut self.bag, Some(topic), t, t, |out| {
                append_cdr(out, &log)
            });
        }
    }

    /// Applies the commands received since the last chunk. A burst of messages of one kind is
    /// coalesced: every one is checked, counted and recorded, the last valid one is applied.
    pub fn apply_inputs(&mut self, solver: &std::sync::mpsc::Sender<Command>) {
        let limits = self.config.node.limits.clone();
        let radius = self.config.wheel.radius;
        // The last valid command of each kind (and target wheelset) wins.
        let mut last: Vec<Option<Command>> = Vec::new();
        let mut last_speed = None;
        let mut keep = |slot: usize, c: Command| {
            if last.len() <= slot {
                last.resize_with(slot + 1, || None);
            }
            last[slot] = Some(c);
        };
        for sample in self.speed_cmd.take_all() {
            let outcome = match sample {
                Ok((msg, info)) => {
                    self.record_input(self.speed_cmd.recorded, &msg, &info);
                    check_speed(msg.data, &limits)
                        .map_err(|e| e.to_string())
                        .map(|v| {
                            last_speed = Some(v);
                            keep(0, Command::Speed(v))
                        })
                }
                Err(e) => Err(format!("speed_cmd: cannot decode a message: {e}")),
            };
            self.count(outcome, "speed_cmd");
        }
        let mut outcomes = Vec::new();
        for (target, input) in &mut self.defect {
            let slot = 2 + 2 * target.map_or(0, |k| k + 1);
            for sample in input.take_all() {
                outcomes.push((
                    "defect",
                    match sample {
                        Ok((msg, info)) => {
                            record_input(&mut self.bag, input.recorded, &msg, &info);
                            check_defect(&msg, &limits)
                                .map_err(|e| e.to_string())
                                .map(|d| keep(slot, Command::Defect(*target, d)))
                        }
                        Err(e) => Err(format!("defect: cannot decode a message: {e}")),
                    },
                ));
            }
        }
        for (target, input) in &mut self.wheel_defect {
            let slot = 3 + 2 * target.map_or(0, |k| k + 1);
            for sample in input.take_all() {
                outcomes.push((
                    "wheel_defect",
                    match sample {
                        Ok((msg, info)) => {
                            record_input(&mut self.bag, input.recorded, &msg, &info);
                            check_wheel_defect(&msg, radius)
                                .map_err(|e| e.to_string())
                                .map(|w| keep(slot, Command::Wheel(*target, w)))
                        }
                        Err(e) => Err(format!("wheel_defect: cannot decode a message: {e}")),
                    },
                ));
            }
        }
        for (topic, outcome) in outcomes {
            self.count(outcome, topic);
        }
        for sample in self.rail_irregularity.take_all() {
            let outcome = match sample {
                Ok((msg, info)) => {
                    self.record_input(self.rail_irregularity.recorded, &msg, &info);
                    check_rail(&msg)
                        .map_err(|e| e.to_string())
                        .map(|r| keep(1, Command::Rail(Box::new(r))))
                }
                Err(e) => Err(format!("rail_irregularity: cannot decode a message: {e}")),
            };
            self.count(outcome, "rail_irregularity");
        }
        for command in last.into_iter().flatten() {
            let _ = solver.send(command);
        }
        // The `speed` parameter follows the last accepted speed_cmd.
        if let Some(v) = last_speed {
            self.control.follow_speed(v);
        }
    }

    fn record_input<M: serde::Serialize>(
        &mut self,
        topic: Option<TopicId>,
        msg: &M,
        info: &MessageInfo,
    ) {
        record_input(&mut self.bag, topic, msg, info);
    }

    fn count(&mut self, outcome: Result<(), String>, topic: &str) {
        match outcome {
            Ok(()) => self.accepted += 1,
            Err(e) => {
                self.refused += 1;
                self.warn(&format!("refused {topic}: {e}; the last valid value stays"));
            }
        }
    }
}

/// What the outputs did.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct PublishCounts {
    /// Messages published (recorded, and sent where a subscription is matched).
    pub published: u64,
    /// Of them, those no subscription was matched to (recorded, not handed to DDS).
    pub unsubscribed: u64,
    /// Those DDS refused.
    pub errors: u64,
}

/// A message waiting for its publication time.
pub(super) enum Pending {
    Signals(SignalChunk),
    /// Of wheelset k (0-based).
    Imu(usize, Imu, WrenchStamped),
    Clock(Clock),
    Speed(Float64),
    Status(SimulationStatus),
    Event(DefectEvent),
}

impl Sim<'_> {
    /// Publishes `/diagnostics` once a wall-clock second (or at once with `now`) and records it.
    pub fn report(&mut self, mut health: super::control::Health, now: bool) {
        if self.bag.as_ref().is_some_and(Recorder::failed) {
            // The recorder said why on stderr; the thread is done with the bag.
            let dir = self.bag.take().map(|r| {
                let dir = r.directory().display().to_string();
                r.finish();
                dir
            });
            let handle = self.node.logging_handle();
            ros2_client::rosout!(
                handle,
                ros2_client::ros2::LogLevel::Error,
                "recording to {} failed; recording stopped, the simulation goes on",
                dir.unwrap_or_default()
            );
        }
        health.recording = self
            .bag
            .as_ref()
            .map(|b| (b.directory().display().to_string(), b.bytes()));
        health.recording_failed = (self.recording_wanted && self.bag.is_none())
            .then(|| "a write to the bag failed (the error is on stderr and /rosout)".to_string());
        if let Some(array) = self.control.report(&health, now) {
            if self.diagnostics_recorded.is_some() {
                let t = now_ns();
                record(&mut self.bag, self.diagnostics_recorded, t, t, |out| {
                    append_cdr(out, &array)
                });
            }
        }
        // What was recorded between publications (inputs, diagnostics, while paused) too.
        if let Some(recorder) = &mut self.bag {
            recorder.send_due();
        }
    }

    pub fn publish(&mut self, message: Pending) {
        let (bag, node, c) = (&mut self.bag, &self.node, &mut self.counts);
        match message {
            Pending::Signals(m) => Self::emit(bag, node, &self.signals, m, c),
            Pending::Imu(k, imu, wrench) => {
                Self::emit(bag, node, &self.imu[k], imu, c);
                Self::emit(bag, node, &self.contact_force[k], wrench, c)
            }
            Pending::Speed(m) => Self::emit(bag, node, &self.speed, m, c),
            Pending::Status(m) => Self::emit(bag, node, &self.status, m, c),
            Pending::Event(m) => Self::emit(bag, node, &self.defect_events, m, c),
            Pending::Clock(m) => {
                if let Some(clock) = &self.clock {
                    Self::emit(bag, node, clock, m, c)
                }
            }
        }
    }
}
