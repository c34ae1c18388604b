//! The standard ROS 2 messages of `recording.mcap`, so that a ROS user's tools (the Python
//! `rosbags` package, `ros2 bag`, Foxglove) open the recording as a ROS 2 bag, and so that
//! `supervisor replay` can read a bag that someone else's robot wrote:
//!
//! - `/joint_states`, `sensor_msgs/msg/JointState`: measured position (rad), velocity (rad/s)
//!   and effort (N·m: the torque the joint delivered over the last interval, what a joint torque
//!   sensor reads) of the joints `joint1`, `joint2`; `header.frame_id` `base_link` (as
//!   `ros2_control`'s joint_state_broadcaster writes it), `header.stamp` the state's stamp in
//!   wall time (the message's log time).
//! - `/effort_command`, `std_msgs/msg/Float64MultiArray`: the commanded torque τ_k (N·m), one
//!   dimension labelled `joints` of size 2, as `ros2_control`'s effort controllers take it.
//!
//! Bodies are CDR (XCDR1, little-endian, with the 4-byte encapsulation header rmw writes), the
//! schemas `ros2msg` text as rosbag2 stores them. The CDR itself is `cdr-encoding`'s (the RustDDS
//! project's serde implementation): it writes into a caller's buffer, so encoding a tick
//! allocates nothing once the buffer has grown, and it reads either byte order.

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};

pub const JOINT_STATES: &str = "/joint_states";
pub const EFFORT_COMMAND: &str = "/effort_command";
pub const JOINT_STATE_TYPE: &str = "sensor_msgs/msg/JointState";
pub const FLOAT64_MULTI_ARRAY_TYPE: &str = "std_msgs/msg/Float64MultiArray";
pub const STRING_TYPE: &str = "std_msgs/msg/String";
/// `std_msgs/msg/String`: one field, no dependencies.
pub const STRING_MSGDEF: &str = "string data\n";
/// The stack's joint names, in the order of its joint arrays.
pub const JOINT_NAMES: [&str; 2] = ["joint1", "joint2"];
pub const FRAME_ID: &str = "base_link";
/// The label of the command's one dimension.
pub const COMMAND_DIM: &str = "joints";

/// `sensor_msgs/msg/JointState` and its dependencies, as rosbag2 writes a `ros2msg` schema.
pub const JOINT_STATE_MSGDEF: &str = "\
std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// `std_msgs/msg/Float64MultiArray` and its dependencies.
pub const FLOAT64_MULTI_ARRAY_MSGDEF: &str = "\
MultiArrayLayout  layout
float64[]         data

================================================================================
MSG: std_msgs/MultiArrayLayout
MultiArrayDimension[] dim
uint32 data_offset

================================================================================
MSG: std_msgs/MultiArrayDimension
string label
uint32 size
uint32 stride
";

/// The encapsulation header of a little-endian plain CDR body.
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    #[error("{0} bytes: shorter than the CDR encapsulation header")]
    Short(usize),
    #[error("encapsulation kind {0:#04x} is not plain CDR (0x00 big-endian, 0x01 little-endian)")]
    Encapsulation(u8),
    #[error("CDR: {0}")]
    Cdr(#[from] cdr_encoding::Error),
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch (a negative time clamps to 0).
    pub fn ns(&self) -> u64 {
        (self.sec as i64 * 1_000_000_000 + self.nanosec as i64).max(0) as u64
    }
}

#[derive(Serialize)]
struct HeaderRef<'a> {
    stamp: Time,
    frame_id: &'a str,
}

#[derive(Serialize)]
struct JointStateRef<'a> {
    header: HeaderRef<'a>,
    name: &'a [&'a str],
    position: &'a [f64],
    velocity: &'a [f64],
    effort: &'a [f64],
}

#[derive(Serialize)]
struct DimRef<'a> {
    label: &'a str,
    size: u32,
    stride: u32,
}

#[derive(Serialize)]
struct LayoutRef<'a> {
    dim: &'a [DimRef<'a>],
    data_offset: u32,
}

#[derive(Serialize)]
struct MultiArrayRef<'a> {
    layout: LayoutRef<'a>,
    data: &'a [f64],
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/msg/JointState`, decoded.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct Dim {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct Layout {
    pub dim: Vec<Dim>,
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`, decoded.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct Float64MultiArray {
    pub layout: Layout,
    pub data: Vec<f64>,
}

fn encode<T: Serialize>(v: &T, buf: &mut Vec<u8>) -> Result<(), Ros2Error> {
    buf.clear();
    buf.extend_from_slice(&CDR_LE);
    // Alignment in CDR counts from the end of the encapsulation header, which is where the
    // serializer's own count starts.
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *buf, v)?;
    Ok(())
}

fn decode<'de, T: Deserialize<'de>>(data: &'de [u8]) -> Result<T, Ros2Error> {
    if data.len() < 4 {
        return Err(Ros2Error::Short(data.len()));
    }
    let body = &data[4..];
    Ok(match data[1] {
        0 => cdr_encoding::from_bytes::<T, BigEndian>(body)?.0,
        1 => cdr_encoding::from_bytes::<T, LittleEndian>(body)?.0,
        k => return Err(Ros2Error::Encapsulation(k)),
    })
}

/// The stack's joint state as a `JointState` body, into `buf` (cleared first).
pub fn encode_joint_state(
    stamp_ns: u64,
    q: &[f64; 2],
    qd: &[f64; 2],
    effort: &[f64; 2],
    buf: &mut Vec<u8>,
) -> Result<(), Ros2Error> {
    encode_joint_state_of(stamp_ns, &JOINT_NAMES, q, qd, effort, buf)
}

/// Any arm's joint state (one name and value per joint) as a `JointState` body, into `buf`.
pub fn encode_joint_state_of(
    stamp_ns: u64,
    names: &[&str],
    q: &[f64],
    qd: &[f64],
    effort: &[f64],
    buf: &mut Vec<u8>,
) -> Result<(), Ros2Error> {
    encode(
        &JointStateRef {
            header: HeaderRef {
                stamp: Time::from_ns(stamp_ns),
                frame_id: FRAME_ID,
            },
            name: names,
            position: q,
            velocity: qd,
            effort,
        },
        buf,
    )
}

/// A torque command as a `Float64MultiArray` body, into `buf` (cleared first).
pub fn encode_effort_command(tau: &[f64; 2], buf: &mut Vec<u8>) -> Result<(), Ros2Error> {
    encode_effort_command_of(tau, buf)
}

/// Any arm's torque command (one entry per joint) as a `Float64MultiArray` body, into `buf`.
pub fn encode_effort_command_of(tau: &[f64], buf: &mut Vec<u8>) -> Result<(), Ros2Error> {
    let n = tau.len() as u32;
    encode(
        &MultiArrayRef {
            layout: LayoutRef {
                dim: &[DimRef {
                    label: COMMAND_DIM,
                    size: n,
                    stride: n,
                }],
                data_offset: 0,
            },
            data: tau,
        },
        buf,
    )
}

#[derive(Serialize, Deserialize)]
struct StringMsg<T> {
    data: T,
}

/// A `std_msgs/msg/String` body, into `buf` (cleared first).
pub fn encode_string(data: &str, buf: &mut Vec<u8>) -> Result<(), Ros2Error> {
    encode(&StringMsg { data }, buf)
}

/// The `data` of a `std_msgs/msg/String` body.
pub fn decode_string(data: &[u8]) -> Result<String, Ros2Error> {
    decode::<StringMsg<String>>(data).map(|m| m.data)
}

pub fn decode_joint_state(data: &[u8]) -> Result<JointState, Ros2Error> {
    decode(data)
}

pub fn decode_float64_multi_array(data: &[u8]) -> Result<Float64MultiArray, Ros2Error> {
    decode(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_joint_state_reads_back_bit_for_bit_with_the_layout_rmw_writes() {
        let mut buf = vec![];
        let q = [0.1 + 0.2, -1e-300];
        let qd = [f64::MIN_POSITIVE, 7.0];
        let e = [-0.0, 1e300];
        encode_joint_state(1_700_000_000_123_456_789, &q, &qd, &e, &mut buf).unwrap();
        // Encapsulation, then the stamp (sec, nanosec) and frame_id's length (10: with its NUL).
        assert_eq!(&buf[..4], &CDR_LE);
        assert_eq!(&buf[4..8], &1_700_000_000i32.to_le_bytes());
        assert_eq!(&buf[8..12], &123_456_789u32.to_le_bytes());
        assert_eq!(&buf[12..16], &10u32.to_le_bytes());
        assert_eq!(&buf[16..26], b"base_link\0");
        let m = decode_joint_state(&buf).unwrap();
        assert_eq!(m.header.stamp.ns(), 1_700_000_000_123_456_789);
        assert_eq!(m.header.frame_id, FRAME_ID);
        assert_eq!(m.name, JOINT_NAMES);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&m.position), bits(&q));
        assert_eq!(bits(&m.velocity), bits(&qd));
        assert_eq!(bits(&m.effort), bits(&e));
    }

    #[test]
    fn a_command_reads_back_and_a_foreign_encapsulation_is_refused() {
        let mut buf = vec![];
        encode_effort_command(&[1.5, -2.25], &mut buf).unwrap();
        let m = decode_float64_multi_array(&buf).unwrap();
        assert_eq!(m.data, [1.5, -2.25]);
        assert_eq!(m.layout.dim[0].label, COMMAND_DIM);
        assert_eq!((m.layout.dim[0].size, m.layout.dim[0].stride), (2, 2));
        buf[1] = 3; // PL_CDR little-endian: not what a JointState is written in
        let e = decode_float64_multi_array(&buf).unwrap_err().to_string();
        assert!(e.contains("not plain CDR"), "{e}");
        assert!(decode_joint_state(&buf[..2]).is_err());
        // A truncated body is an error, never a panic.
        buf[1] = 1;
        assert!(decode_float64_multi_array(&buf[..buf.len() - 3]).is_err());
        // A String as rmw writes it: the length counts the terminating NUL.
        encode_string("{\"kind\":\"fault\"}", &mut buf).unwrap();
        assert_eq!(&buf[4..8], &17u32.to_le_bytes());
        assert_eq!(buf.last(), Some(&0));
        assert_eq!(decode_string(&buf).unwrap(), "{\"kind\":\"fault\"}");
    }
}
