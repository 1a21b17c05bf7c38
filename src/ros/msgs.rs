//! ROS 2 message types of the node, mirroring the interface files: ours in `msg/msg/*.msg`
//! (package `wheel_rail_msgs`), the standard ones vendored in `src/ros/interfaces/` (copies of
//! the upstream `.msg` files). The MCAP schemas are those texts themselves, and the tests check
//! that every Rust struct has the fields of its file, in order and of matching kind.
//!
//! Field order is the wire layout (CDR): do not reorder a struct without its `.msg` file.

use serde::{Deserialize, Serialize};

/// A ROS 2 message with its interface name and definition.
pub trait Interface: Serialize {
    /// `package/Type` (the MCAP schema name is `package/msg/Type`).
    const NAME: &'static str;

    /// Appends the message's CDR payload to `out` ([`append_cdr`]; a type may write the same
    /// bytes faster).
    fn write_cdr(&self, out: &mut Vec<u8>) {
        append_cdr(out, self)
    }

    /// The message's CDR payload.
    fn cdr(&self) -> Vec<u8> {
        // Room for the largest fixed-size message, `sensor_msgs/Imu` (~330 bytes).
        let mut out = Vec::with_capacity(512);
        self.write_cdr(&mut out);
        out
    }

    fn package() -> &'static str {
        Self::NAME.split('/').next().expect("package/Type")
    }

    fn type_name() -> &'static str {
        Self::NAME.split('/').nth(1).expect("package/Type")
    }
}

/// The `.msg` text of a known interface (`package/Type`).
pub fn definition(name: &str) -> Option<&'static str> {
    Some(match name {
        "builtin_interfaces/Time" => include_str!("interfaces/builtin_interfaces/Time.msg"),
        "std_msgs/Header" => include_str!("interfaces/std_msgs/Header.msg"),
        "std_msgs/Float64" => include_str!("interfaces/std_msgs/Float64.msg"),
        "geometry_msgs/Vector3" => include_str!("interfaces/geometry_msgs/Vector3.msg"),
        "geometry_msgs/Quaternion" => include_str!("interfaces/geometry_msgs/Quaternion.msg"),
        "geometry_msgs/Wrench" => include_str!("interfaces/geometry_msgs/Wrench.msg"),
        "geometry_msgs/WrenchStamped" => {
            include_str!("interfaces/geometry_msgs/WrenchStamped.msg")
        }
        "sensor_msgs/Imu" => include_str!("interfaces/sensor_msgs/Imu.msg"),
        "rcl_interfaces/Log" => include_str!("interfaces/rcl_interfaces/Log.msg"),
        "rosgraph_msgs/Clock" => include_str!("interfaces/rosgraph_msgs/Clock.msg"),
        "diagnostic_msgs/DiagnosticArray" => {
            include_str!("interfaces/diagnostic_msgs/DiagnosticArray.msg")
        }
        "diagnostic_msgs/DiagnosticStatus" => {
            include_str!("interfaces/diagnostic_msgs/DiagnosticStatus.msg")
        }
        "diagnostic_msgs/KeyValue" => include_str!("interfaces/diagnostic_msgs/KeyValue.msg"),
        "wheel_rail_msgs/PolygonalDefect" => include_str!("../../msg/msg/PolygonalDefect.msg"),
        "wheel_rail_msgs/SignalChunk" => include_str!("../../msg/msg/SignalChunk.msg"),
        "wheel_rail_msgs/SimulationStatus" => include_str!("../../msg/msg/SimulationStatus.msg"),
        "wheel_rail_msgs/WheelDefect" => include_str!("../../msg/msg/WheelDefect.msg"),
        "wheel_rail_msgs/RailIrregularity" => include_str!("../../msg/msg/RailIrregularity.msg"),
        "wheel_rail_msgs/DefectEvent" => include_str!("../../msg/msg/DefectEvent.msg"),
        _ => return None,
    })
}

/// One field declaration of a `.msg` file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Element type, with the package made explicit for nested messages (`std_msgs/Header`).
    pub element: String,
    /// None: scalar; Some(None): unbounded sequence; Some(Some(n)): fixed array of n.
    pub array: Option<Option<usize>>,
    pub name: String,
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// Field declarations of a `.msg` text of `package` (comments, constants and blank lines skipped).
pub fn fields(package: &str, text: &str) -> Vec<Field> {
    text.lines()
        .filter_map(|line| {
            let line = line.split('#').next().unwrap_or("").trim();
            let mut words = line.split_whitespace();
            let ty = words.next()?;
            let name = words.next()?;
            if name.contains('=') || words.next().is_some_and(|w| w.starts_with('=')) {
                return None; // a constant
            }
            let (base, array) = match ty.find('[') {
                Some(i) => {
                    let inner = &ty[i + 1..ty.len() - 1];
                    (&ty[..i], Some(inner.parse().ok()))
                }
                None => (ty, None),
            };
            let element = if PRIMITIVES.contains(&base) || base.contains('/') {
                base.to_string()
            } else if base == "Header" {
                "std_msgs/Header".to_string()
            } else {
                format!("{package}/{base}")
            };
            Some(Field {
                element,
                array,
                name: name.to_string(),
            })
        })
        .collect()
}

/// The `ros2msg` schema as rosbag2 writes it: the type's text, then each nested type once
/// (depth first, in order of appearance) after a line of 80 `=` and `MSG: package/Type`.
pub fn schema_text(name: &str) -> String {
    fn collect(name: &str, seen: &mut Vec<String>) {
        let package = name.split('/').next().unwrap_or("");
        let text = definition(name).unwrap_or_else(|| panic!("unknown interface {name}"));
        for f in fields(package, text) {
            if f.element.contains('/') && !seen.contains(&f.element) {
                seen.push(f.element.clone());
                collect(&f.element, seen);
            }
        }
    }
    let mut nested = Vec::new();
    collect(name, &mut nested);
    let mut text = definition(name).expect("known interface").to_string();
    for dep in nested {
        if !text.ends_with('\n') {
            text.push('\n');
        }
        text.push_str(&"=".repeat(80));
        text.push_str("\nMSG: ");
        text.push_str(&dep);
        text.push('\n');
        text.push_str(definition(&dep).expect("known interface"));
    }
    text
}

/// builtin_interfaces/Time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn nanos(&self) -> u64 {
        self.sec as u64 * 1_000_000_000 + self.nanosec as u64
    }
}

/// std_msgs/Header.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// std_msgs/Float64.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64 {
    pub data: f64,
}

/// geometry_msgs/Vector3.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// geometry_msgs/Quaternion.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// sensor_msgs/Imu.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    pub header: Header,
    pub orientation: Quaternion,
    pub orientation_covariance: [f64; 9],
    pub angular_velocity: Vector3,
    pub angular_velocity_covariance: [f64; 9],
    pub linear_acceleration: Vector3,
    pub linear_acceleration_covariance: [f64; 9],
}

/// geometry_msgs/Wrench.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    pub force: Vector3,
    pub torque: Vector3,
}

/// geometry_msgs/WrenchStamped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    pub header: Header,
    pub wrench: Wrench,
}

/// wheel_rail_msgs/PolygonalDefect (msg/msg/PolygonalDefect.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PolygonalDefect {
    pub orders: Vec<u32>,
    pub amplitudes: Vec<f64>,
    pub phases: Vec<f64>,
    pub wheel_radius: f64,
}

/// wheel_rail_msgs/SignalChunk (msg/msg/SignalChunk.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SignalChunk {
    pub header: Header,
    pub chunk_index: u64,
    pub wheelset: u32,
    pub first_sample_index: u64,
    pub sample_rate: f64,
    pub speed: f64,
    pub acceleration: f64,
    pub position: f64,
    pub contact_force: Vec<f64>,
    pub wheel_displacement: Vec<f64>,
    pub rail_displacement: Vec<f64>,
    pub deflection: Vec<f64>,
    pub in_contact: Vec<u8>,
    pub axle_box_acceleration: Vec<f64>,
    pub wheel_angle: Vec<f64>,
    pub revolution_pulse: Vec<u8>,
    pub wheel_irregularity: Vec<f64>,
    pub rail_irregularity: Vec<f64>,
    pub wheel_defect: Vec<u16>,
    pub rail_defect: Vec<u16>,
}

/// wheel_rail_msgs/WheelDefect (msg/msg/WheelDefect.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WheelDefect {
    pub flat_lengths: Vec<f64>,
    pub flat_depths: Vec<f64>,
    pub flat_starts: Vec<f64>,
    pub flat_shapes: Vec<u8>,
    pub profile_angles: Vec<f64>,
    pub profile_deviations: Vec<f64>,
}

/// wheel_rail_msgs/RailIrregularity (msg/msg/RailIrregularity.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RailIrregularity {
    pub defect_kinds: Vec<u8>,
    pub defect_positions: Vec<f64>,
    pub defect_depths: Vec<f64>,
    pub defect_lengths: Vec<f64>,
    pub roughness_spectra: Vec<String>,
    pub roughness_seeds: Vec<u64>,
    pub roughness_offsets_db: Vec<f64>,
    pub profile_positions: Vec<f64>,
    pub profile_heights: Vec<f64>,
    pub profile_periodic: bool,
}

/// wheel_rail_msgs/DefectEvent (msg/msg/DefectEvent.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DefectEvent {
    pub header: Header,
    pub wheelset: u32,
    pub kind: String,
    pub id: u32,
    pub position: f64,
    pub wheel_angle: f64,
    pub revolution: i64,
}

/// wheel_rail_msgs/SimulationStatus (msg/msg/SimulationStatus.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SimulationStatus {
    pub header: Header,
    pub chunk_index: u64,
    pub sim_time: f64,
    pub speed: f64,
    pub target_speed: f64,
    pub position: f64,
    pub window: f64,
    pub force_max: f64,
    pub force_min: f64,
    pub force_effective: f64,
    pub contact_loss_fraction: f64,
    pub real_time_factor: f64,
    pub solver_time: f64,
    pub chunk_budget: f64,
    pub overruns: u64,
    pub refused_inputs: u64,
    pub accepted_inputs: u64,
}

/// rcl_interfaces/Log (what `/rosout` carries; recorded next to the node's own topics).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Log {
    pub stamp: Time,
    pub level: u8,
    pub name: String,
    pub msg: String,
    pub file: String,
    pub function: String,
    pub line: u32,
}

/// rosgraph_msgs/Clock (what `/clock` carries).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

/// diagnostic_msgs/KeyValue.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// diagnostic_msgs/DiagnosticStatus; `level` is one of the constants below.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;
}

/// diagnostic_msgs/DiagnosticArray (what `/diagnostics` carries).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

/// std_srvs/SetBool request (`~/pause`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SetBoolRequest {
    pub data: bool,
}

/// std_srvs/SetBool and std_srvs/Trigger response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SuccessResponse {
    pub success: bool,
    pub message: String,
}

/// std_srvs/Trigger request (`~/reset`): an empty message, which the IDL gives one byte.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerRequest {
    pub structure_needs_at_least_one_member: u8,
}

impl ros2_client::Message for SetBoolRequest {}
impl ros2_client::Message for SuccessResponse {}
impl ros2_client::Message for TriggerRequest {}

macro_rules! interface {
    ($($ty:ty => $name:literal),* $(,)?) => {
        $(impl Interface for $ty { const NAME: &'static str = $name; })*
        $(impl ros2_client::Message for $ty {})*
    };
}

interface! {
    Float64 => "std_msgs/Float64",
    Imu => "sensor_msgs/Imu",
    WrenchStamped => "geometry_msgs/WrenchStamped",
    PolygonalDefect => "wheel_rail_msgs/PolygonalDefect",
    SimulationStatus => "wheel_rail_msgs/SimulationStatus",
    WheelDefect => "wheel_rail_msgs/WheelDefect",
    RailIrregularity => "wheel_rail_msgs/RailIrregularity",
    DefectEvent => "wheel_rail_msgs/DefectEvent",
    Log => "rcl_interfaces/Log",
    Clock => "rosgraph_msgs/Clock",
    DiagnosticArray => "diagnostic_msgs/DiagnosticArray",
}

impl Interface for SignalChunk {
    const NAME: &'static str = "wheel_rail_msgs/SignalChunk";

    /// [`to_cdr`] byte for byte, each sample array copied in one piece: through serde, value by
    /// value (~6000 per message of 500 samples), they were about a tenth of the node's output
    /// thread (test `the_same_bytes_as_cdr_encoding`).
    fn write_cdr(&self, out: &mut Vec<u8>) {
        use super::cdr::{write_body, write_sequence};
        // The head and twelve lengths (with padding) in 256 bytes, 70 bytes a sample.
        out.reserve(256 + 70 * self.contact_force.len());
        out.extend_from_slice(&ENCAPSULATION);
        let body = out.len();
        let head = (
            &self.header,
            self.chunk_index,
            self.wheelset,
            self.first_sample_index,
            self.sample_rate,
            self.speed,
            self.acceleration,
            self.position,
        );
        write_body(out, body, &head).expect("plain fields always serialize");
        write_sequence(out, body, &self.contact_force);
        write_sequence(out, body, &self.wheel_displacement);
        write_sequence(out, body, &self.rail_displacement);
        write_sequence(out, body, &self.deflection);
        write_sequence(out, body, &self.in_contact);
        write_sequence(out, body, &self.axle_box_acceleration);
        write_sequence(out, body, &self.wheel_angle);
        write_sequence(out, body, &self.revolution_pulse);
        write_sequence(out, body, &self.wheel_irregularity);
        write_sequence(out, body, &self.rail_irregularity);
        write_sequence(out, body, &self.wheel_defect);
        write_sequence(out, body, &self.rail_defect);
    }
}

impl ros2_client::Message for SignalChunk {}

/// The 4-byte encapsulation header of a payload: CDR, little endian.
const ENCAPSULATION: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// CDR payload as it goes on the wire and into MCAP: the 4-byte encapsulation header
/// (CDR little endian) followed by the message.
pub fn to_cdr<M: Serialize + ?Sized>(message: &M) -> Vec<u8> {
    let mut out = Vec::with_capacity(512);
    append_cdr(&mut out, message);
    out
}

/// [`to_cdr`] appended to `out` (the CDR alignment counts from where the payload starts).
pub fn append_cdr<M: Serialize + ?Sized>(out: &mut Vec<u8>, message: &M) {
    out.extend_from_slice(&ENCAPSULATION);
    let body = out.len();
    super::cdr::write_body(out, body, message).expect("plain message types always serialize");
}

/// Decodes a CDR payload with its encapsulation header (little or big endian).
pub fn from_cdr<M: serde::de::DeserializeOwned>(payload: &[u8]) -> Option<M> {
    let body = payload.get(4..)?;
    match payload.get(..2)? {
        [0x00, 0x01] => cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(body).ok(),
        [0x00, 0x00] => cdr_encoding::from_bytes::<M, byteorder::BigEndian>(body).ok(),
        _ => None,
    }
    .map(|(m, _)| m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    /// Checks that a JSON rendering of a struct has exactly the fields of the interface `name`
    /// in order, each of a kind its declared type allows; recurses into nested messages.
    fn check_matches(name: &str, json: &str) {
        let package = name.split('/').next().unwrap();
        let declared = fields(package, definition(name).unwrap());
        // serde_json is built with `preserve_order`: object keys keep the wire order.
        let actual: serde_json::Map<String, Value> = serde_json::from_str(json).unwrap();
        let names: Vec<&str> = actual.keys().map(|k| k.as_str()).collect();
        let wanted: Vec<&str> = declared.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, wanted, "{name}: fields differ from its .msg file");
        for (f, v) in declared.iter().zip(actual.values()) {
            let element_ok = |v: &Value| match f.element.as_str() {
                "string" => v.is_string(),
                "float64" | "float32" => v.is_number(),
                "bool" => v.is_boolean(),
                e if e.contains('/') => {
                    check_matches(e, &v.to_string());
                    true
                }
                "int32" | "int64" | "int8" | "int16" => v.is_i64(),
                _ => v.is_u64(),
            };
            match f.array {
                None => assert!(element_ok(v), "{name}.{}: {v} is not {}", f.name, f.element),
                Some(len) => {
                    let items = v.as_array().unwrap_or_else(|| panic!("{name}.{}", f.name));
                    if let Some(n) = len {
                        assert_eq!(items.len(), n, "{name}.{}", f.name);
                    }
                    assert!(items.iter().all(element_ok), "{name}.{}", f.name);
                }
            }
        }
    }

    /// Sequences are empty in a default message, so their element kinds are checked on the
    /// wire instead (the interop tests decode the node's messages with these schemas).
    fn check<M: Interface + Default>() {
        check_matches(M::NAME, &serde_json::to_string(&M::default()).unwrap());
    }

    #[test]
    fn rust_types_match_their_interface_files() {
        check::<Float64>();
        check::<Imu>();
        check::<WrenchStamped>();
        check::<PolygonalDefect>();
        check::<SignalChunk>();
        check::<SimulationStatus>();
        check::<WheelDefect>();
        check::<RailIrregularity>();
        check::<DefectEvent>();
        check::<Log>();
        check::<Clock>();
        check::<DiagnosticArray>();
        check_matches(
            "diagnostic_msgs/DiagnosticStatus",
            &serde_json::to_string(&DiagnosticStatus::default()).unwrap(),
        );
    }

    /// A JSON value of interface `name` with every field set, sequences of 1-3 elements and
    /// strings of 0-4 bytes varying with `salt`, so that every alignment case comes up.
    fn filled(name: &str, salt: usize) -> Value {
        let package = name.split('/').next().unwrap();
        let mut object = serde_json::Map::new();
        for (k, f) in fields(package, definition(name).unwrap())
            .iter()
            .enumerate()
        {
            let salt = salt + k;
            let element = |i: usize| -> Value {
                let n = salt + i;
                match f.element.as_str() {
                    "string" => Value::from("abcd"[..n % 5].to_string()),
                    "float64" | "float32" => Value::from(n as f64 * 1.25 - 3.0),
                    "bool" => Value::from(n % 2 == 1),
                    "int32" | "int64" | "int8" | "int16" => Value::from(n as i64 % 100 - 50),
                    e if e.contains('/') => filled(e, n),
                    _ => Value::from(n as u64 % 200),
                }
            };
            let value = match f.array {
                None => element(0),
                Some(len) => Value::from(
                    (0..len.unwrap_or(1 + salt % 3))
                        .map(element)
                        .collect::<Vec<_>>(),
                ),
            };
            object.insert(f.name.clone(), value);
        }
        Value::Object(object)
    }

    /// The node's own CDR writer against `cdr_encoding` (what RustDDS puts on the wire).
    fn same_bytes<M: Interface + Default + serde::de::DeserializeOwned>() {
        for salt in 0..8 {
            let message: M = serde_json::from_value(filled(M::NAME, salt)).unwrap();
            for m in [&message, &M::default()] {
                let mut reference = vec![0x00, 0x01, 0x00, 0x00];
                reference.extend(cdr_encoding::to_vec::<M, byteorder::LittleEndian>(m).unwrap());
                assert_eq!(to_cdr(m), reference, "{} (salt {salt})", M::NAME);
                assert_eq!(m.cdr(), reference, "{}, its own cdr (salt {salt})", M::NAME);
                // Appended behind other bytes (as into the recorder's batches), the alignment
                // still counts from the payload's own start.
                let mut batch = vec![7u8; 3 + salt];
                m.write_cdr(&mut batch);
                assert_eq!(
                    batch[3 + salt..],
                    reference,
                    "{}, appended (salt {salt})",
                    M::NAME
                );
            }
        }
    }

    #[test]
    fn the_same_bytes_as_cdr_encoding() {
        same_bytes::<Float64>();
        same_bytes::<Imu>();
        same_bytes::<WrenchStamped>();
        same_bytes::<PolygonalDefect>();
        same_bytes::<SignalChunk>();
        same_bytes::<SimulationStatus>();
        same_bytes::<WheelDefect>();
        same_bytes::<RailIrregularity>();
        same_bytes::<DefectEvent>();
        same_bytes::<Log>();
        same_bytes::<Clock>();
        same_bytes::<DiagnosticArray>();
        // What the messages do not use: options, enums, chars, tuples, wide integers.
        #[derive(Serialize)]
        enum Kind {
            Plain,
            Wrapped(u16),
            Pair(u8, f64),
            Named { x: i8, y: f32 },
        }
        let others = (
            Some(3u8),
            None::<f64>,
            [
                Kind::Plain,
                Kind::Wrapped(7),
                Kind::Pair(1, 2.5),
                Kind::Named { x: -1, y: 0.5 },
            ],
            ('é', true, -5i64, 9u128, "x"),
        );
        let mut reference = vec![0x00, 0x01, 0x00, 0x00];
        reference.extend(cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&others).unwrap());
        assert_eq!(to_cdr(&others), reference);
    }

    #[test]
    fn a_field_renamed_in_rust_is_caught() {
        #[derive(Serialize, Default)]
        struct Wrong {
            data2: f64,
        }
        let r = std::panic::catch_unwind(|| {
            check_matches(
                "std_msgs/Float64",
                &serde_json::to_string(&Wrong::default()).unwrap(),
            )
        });
        assert!(r.is_err());
    }

    #[test]
    fn schema_lists_nested_types_once_in_rosbag2_layout() {
        let s = schema_text("sensor_msgs/Imu");
        let sep = format!("{}\nMSG: ", "=".repeat(80));
        let deps: Vec<&str> = s
            .split(&sep)
            .skip(1)
            .map(|part| part.lines().next().unwrap())
            .collect();
        assert_eq!(
            deps,
            [
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Quaternion",
                "geometry_msgs/Vector3"
            ]
        );
        assert!(schema_text("std_msgs/Float64").ends_with("float64 data\n"));
    }

    #[test]
    fn cdr_layout_of_a_header() {
        // CDR: int32 sec, uint32 nanosec, string = u32 length (with NUL) + bytes + NUL.
        let h = Header {
            stamp: Time { sec: 1, nanosec: 2 },
            frame_id: "ab".into(),
        };
        assert_eq!(
            to_cdr(&h),
            [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]
        );
    }
}
