//! What a ROS 2 user drives the node with besides its topics: the parameter services (served
//! here, so that `describe` tells each parameter's range and meaning), `~/pause`
//! (std_srvs/SetBool), `~/reset` (std_srvs/Trigger), and what it reports: `/diagnostics`
//! (diagnostic_msgs/DiagnosticArray, 1 Hz of wall-clock time, as `diagnostic_updater` does)
//! and `/parameter_events`. Requests are answered from the chunk loop, between publications.

use super::{ros_err, NodeError};
use crate::ros::msgs::{
    DiagnosticArray, DiagnosticStatus, Header, KeyValue, SetBoolRequest, SuccessResponse,
    TriggerRequest,
};
use crate::ros::parameters::{Effect, NodeParameters};
use ros2_client::parameters::raw;
use ros2_client::qos::{History, QosProfile as Qos};
use ros2_client::rcl_interfaces as rcl;
use ros2_client::service::Server;
use ros2_client::{Message, Name, Node, Publisher, ServiceMapping, ServiceTypeName};
use std::time::{Duration, Instant};

/// What the loop must do after a request.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Pause(bool),
    Reset,
    Speed(f64),
    RateFactor(f64),
    Sensor(crate::config::SensorConfig),
}

/// The loop's state as `/diagnostics` reports it.
#[derive(Debug, Clone, Default)]
pub struct Health {
    pub sim_time: f64,
    pub real_time_factor: f64,
    pub overruns: u64,
    pub refused_inputs: u64,
    pub contact_loss_fraction: f64,
    pub paused: bool,
    /// The bag directory and its size while recording.
    pub recording: Option<(String, u64)>,
    /// Why recording stopped, if it did.
    pub recording_failed: Option<String>,
    pub stamp: crate::ros::msgs::Time,
}

/// Level and message of a report, as `diagnostic_updater` would give them: ERROR when
/// recording stopped, WARN with every reason (overruns or refused inputs since the last
/// report, loss of contact in the status window), else OK.
fn assess(health: &Health, new_overruns: u64, new_refused: u64) -> (u8, String) {
    let mut warnings = Vec::new();
    if new_overruns > 0 {
        warnings.push(format!(
            "{new_overruns} chunk overrun(s) in the last second"
        ));
    }
    if health.contact_loss_fraction > 0.0 {
        warnings.push(format!(
            "loss of contact {:.1} % of the status window",
            100.0 * health.contact_loss_fraction
        ));
    }
    if new_refused > 0 {
        warnings.push(format!("{new_refused} input(s) refused in the last second"));
    }
    if let Some(reason) = &health.recording_failed {
        (
            DiagnosticStatus::ERROR,
            format!("recording stopped: {reason}"),
        )
    } else if !warnings.is_empty() {
        (DiagnosticStatus::WARN, warnings.join("; "))
    } else if health.paused {
        (DiagnosticStatus::OK, "paused".to_string())
    } else {
        (DiagnosticStatus::OK, "running".to_string())
    }
}

struct Servers {
    get: Server<rcl::GetParametersRequest, rcl::GetParametersResponse>,
    get_types: Server<rcl::GetParameterTypesRequest, rcl::GetParameterTypesResponse>,
    set: Server<rcl::SetParametersRequest, rcl::SetParametersResponse>,
    set_atomically: Server<rcl::SetParametersRequest, rcl::SetParametersAtomicallyResponse>,
    list: Server<rcl::ListParametersRequest, rcl::ListParametersResponse>,
    describe: Server<rcl::DescribeParametersRequest, rcl::DescribeParametersResponse>,
    pause: Server<SetBoolRequest, SuccessResponse>,
    reset: Server<TriggerRequest, SuccessResponse>,
}

/// The node's services, its parameters and its reports.
pub struct Control {
    servers: Servers,
    pub parameters: NodeParameters,
    parameter_events: Publisher<raw::ParameterEvent>,
    diagnostics: Publisher<DiagnosticArray>,
    fqn: String,
    hardware_id: String,
    last_report: Option<Instant>,
    /// Counters at the last report: a WARN says what happened since.
    reported_overruns: u64,
    reported_refused: u64,
}

/// The server of the service `~/name` at the name `resolve` gives it (remaps apply to
/// services as in rcl).
fn server<Req: Message + Clone + 'static, Resp: Message + 'static>(
    node: &mut Node,
    resolve: &dyn Fn(&str) -> String,
    name: &str,
    package: &str,
    type_name: &str,
) -> Result<Server<Req, Resp>, NodeError> {
    // The QoS ros2-client gives its own parameter services.
    let qos = Qos::publisher_default().history(History::KeepLast { depth: 1 });
    node.create_server(
        ServiceMapping::Enhanced,
        &Name::parse(&resolve(&format!("~/{name}"))).map_err(ros_err)?,
        &ServiceTypeName::new(package, type_name),
        qos.clone(),
        qos,
    )
    .map_err(ros_err)
}

impl Control {
    /// Creates the services of `node` (named `fqn`, e.g. `/wheel_rail/wheel_rail_sim`), each
    /// `~/name` at the name `resolve` gives it.
    pub fn new(
        node: &mut Node,
        context: &ros2_client::Context,
        fqn: &str,
        resolve: &dyn Fn(&str) -> String,
        parameters: NodeParameters,
        diagnostics_topic: &str,
        depth: u32,
    ) -> Result<Self, NodeError> {
        let p = "rcl_interfaces";
        let servers = Servers {
            get: server(node, resolve, "get_parameters", p, "GetParameters")?,
            get_types: server(node, resolve, "get_parameter_types", p, "GetParameterTypes")?,
            set: server(node, resolve, "set_parameters", p, "SetParameters")?,
            set_atomically: server(
                node,
                resolve,
                "set_parameters_atomically",
                p,
                "SetParametersAtomically",
            )?,
            list: server(node, resolve, "list_parameters", p, "ListParameters")?,
            describe: server(
                node,
                resolve,
                "describe_parameters",
                p,
                "DescribeParameters",
            )?,
            pause: server(node, resolve, "pause", "std_srvs", "SetBool")?,
            reset: server(node, resolve, "reset", "std_srvs", "Trigger")?,
        };
        let parameter_events = node
            .create_publisher(&context.get_parameter_events_topic(), None)
            .map_err(ros_err)?;
        let topic = super::io::create_topic::<DiagnosticArray>(node, diagnostics_topic, depth)?;
        Ok(Self {
            servers,
            parameters,
            parameter_events,
            diagnostics: node.create_publisher(&topic, None).map_err(ros_err)?,
            fqn: fqn.to_string(),
            hardware_id: format!("wheelrail {}", env!("CARGO_PKG_VERSION")),
            last_report: None,
            reported_overruns: 0,
            reported_refused: 0,
        })
    }

    /// Answers every waiting request; returns what the loop must do, in order.
    pub fn poll(&mut self, paused: bool) -> Vec<Action> {
        let mut actions = Vec::new();
        let s = &self.servers;
        while let Ok(Some((id, req))) = s.get.receive_request() {
            let values = req
                .names
                .iter()
                .map(|n| self.parameters.get(n).into())
                .collect();
            let _ = s
                .get
                .send_response(id, rcl::GetParametersResponse { values });
        }
        while let Ok(Some((id, req))) = s.get_types.receive_request() {
            let values = req
                .names
                .iter()
                .map(|n| self.parameters.get(n).to_parameter_type() as u8)
                .collect();
            let _ = s
                .get_types
                .send_response(id, rcl::GetParameterTypesResponse { values });
        }
        while let Ok(Some((id, req))) = s.list.receive_request() {
            let (names, prefixes) = self.parameters.list(&req.prefixes, req.depth);
            let result = rcl::ListParametersResult { names, prefixes };
            let _ = s
                .list
                .send_response(id, rcl::ListParametersResponse { result });
        }
        while let Ok(Some((id, req))) = s.describe.receive_request() {
            let values = req
                .names
                .iter()
                .map(|n| self.parameters.describe(n))
                .collect();
            let _ = s
                .describe
                .send_response(id, rcl::DescribeParametersResponse { values });
        }
        while let Ok(Some((id, req))) = self.servers.set.receive_request() {
            let results = req
                .parameter
                .into_iter()
                .map(|p| self.set_one(p, &mut actions))
                .collect();
            let _ = self
                .servers
                .set
                .send_response(id, rcl::SetParametersResponse { results });
        }
        while let Ok(Some((id, req))) = self.servers.set_atomically.receive_request() {
            // All or nothing: every value is tried on a copy first.
            let mut trial = self.parameters.clone();
            let refused = req
                .parameter
                .iter()
                .find_map(|p| trial.set(&p.name, &p.value.clone().into()).err());
            let result = match refused {
                Some(reason) => raw::SetParametersResult {
                    successful: false,
                    reason,
                },
                None => {
                    let results: Vec<_> = req
                        .parameter
                        .into_iter()
                        .map(|p| self.set_one(p, &mut actions))
                        .collect();
                    results.into_iter().find(|r| !r.successful).unwrap_or(
                        raw::SetParametersResult {
                            successful: true,
                            reason: String::new(),
                        },
                    )
                }
            };
            let _ = self
                .servers
                .set_atomically
                .send_response(id, rcl::SetParametersAtomicallyResponse { result });
        }
        let mut now_paused = paused;
        while let Ok(Some((id, req))) = self.servers.pause.receive_request() {
            let message = match (req.data, now_paused) {
                (true, true) => "already paused",
                (true, false) => "paused: simulation, outputs and /clock stopped",
                (false, false) => "already running",
                (false, true) => "resumed",
            };
            now_paused = req.data;
            actions.push(Action::Pause(req.data));
            let _ = self.servers.pause.send_response(
                id,
                SuccessResponse {
                    success: true,
                    message: message.into(),
                },
            );
        }
        while let Ok(Some((id, _))) = self.servers.reset.receive_request() {
            actions.push(Action::Reset);
            let _ = self.servers.reset.send_response(
                id,
                SuccessResponse {
                    success: true,
                    message: "back to static equilibrium at the current speed from the next \
                              chunk the solver starts (time and sample index continue)"
                        .into(),
                },
            );
        }
        actions
    }

    fn set_one(
        &mut self,
        p: raw::Parameter,
        actions: &mut Vec<Action>,
    ) -> raw::SetParametersResult {
        let value: ros2_client::parameters::ParameterValue = p.value.clone().into();
        match self.parameters.set(&p.name, &value) {
            Ok(effect) => {
                let c = self.parameters.config();
                match effect {
                    Effect::Speed => actions.push(Action::Speed(c.run.speed)),
                    Effect::RateFactor => actions.push(Action::RateFactor(c.node.rate_factor)),
                    Effect::Sensor => actions.push(Action::Sensor(c.node.imu.sensor.clone())),
                    Effect::Stored => {}
                }
                let stored = raw::Parameter {
                    name: p.name.clone(),
                    value: self.parameters.get(&p.name).into(),
                };
                self.announce(vec![stored]);
                raw::SetParametersResult {
                    successful: true,
                    reason: String::new(),
                }
            }
            Err(reason) => raw::SetParametersResult {
                successful: false,
                reason,
            },
        }
    }

    /// Publishes changed parameters on `/parameter_events`.
    pub fn announce(&mut self, changed: Vec<raw::Parameter>) {
        let event = raw::ParameterEvent {
            stamp: ros2_client::builtin_interfaces::Time::now(),
            node: self.fqn.clone(),
            new_parameters: vec![],
            changed_parameters: changed,
            deleted_parameters: vec![],
        };
        // A lost event is not worth more than the change itself, which is made.
        let _ = self.parameter_events.publish(event);
    }

    /// A speed accepted on `speed_cmd`: the `speed` parameter follows.
    pub fn follow_speed(&mut self, speed: f64) {
        if let Some(p) = self.parameters.follow_speed(speed) {
            self.announce(vec![p]);
        }
    }

    /// Publishes `/diagnostics` when a wall-clock second has passed since the last report
    /// (or at once with `now`); returns the message it published.
    pub fn report(&mut self, health: &Health, now: bool) -> Option<DiagnosticArray> {
        if !now
            && self
                .last_report
                .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return None;
        }
        self.last_report = Some(Instant::now());
        let new_overruns = health.overruns - self.reported_overruns.min(health.overruns);
        let new_refused = health.refused_inputs - self.reported_refused.min(health.refused_inputs);
        self.reported_overruns = health.overruns;
        self.reported_refused = health.refused_inputs;
        let (level, message) = assess(health, new_overruns, new_refused);
        let kv = |key: &str, value: String| KeyValue {
            key: key.into(),
            value,
        };
        let mut values = vec![
            kv("simulated time [s]", format!("{:.3}", health.sim_time)),
            kv(
                "real-time factor",
                format!("{:.2}", health.real_time_factor),
            ),
            kv("overruns", health.overruns.to_string()),
            kv("refused inputs", health.refused_inputs.to_string()),
            kv(
                "contact loss fraction",
                format!("{:.4}", health.contact_loss_fraction),
            ),
            kv("paused", health.paused.to_string()),
        ];
        values.push(match &health.recording {
            Some((dir, bytes)) => kv("recording", format!("{dir} ({bytes} bytes)")),
            None => kv("recording", "off".into()),
        });
        let array = DiagnosticArray {
            header: Header {
                stamp: health.stamp,
                frame_id: String::new(),
            },
            status: vec![DiagnosticStatus {
                level,
                name: format!("{}: simulation", self.fqn.rsplit('/').next().unwrap_or("")),
                message,
                hardware_id: self.hardware_id.clone(),
                values,
            }],
        };
        let _ = self.diagnostics.publish(array.clone());
        Some(array)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_follow_diagnostic_updater() {
        let ok = Health::default();
        assert_eq!(assess(&ok, 0, 0), (DiagnosticStatus::OK, "running".into()));
        let paused = Health {
            paused: true,
            ..Health::default()
        };
        assert_eq!(assess(&paused, 0, 0).1, "paused");
        let (level, message) = assess(
            &Health {
                contact_loss_fraction: 0.25,
                ..Health::default()
            },
            2,
            1,
        );
        assert_eq!(level, DiagnosticStatus::WARN);
        for part in [
            "2 chunk overrun",
            "loss of contact 25.0 %",
            "1 input(s) refused",
        ] {
            assert!(message.contains(part), "{message}");
        }
        let failed = Health {
            recording_failed: Some("disk full".into()),
            ..Health::default()
        };
        assert_eq!(assess(&failed, 3, 0).0, DiagnosticStatus::ERROR);
    }
}
