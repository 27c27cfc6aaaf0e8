//! The two datagrams as typed values, exactly as on the wire (fri.md sections 2-5), and
//! their codec. Fields keep KUKA's orderings here; `crate::convert` is the one place that
//! turns them into conventional vectors and matrices.

use std::fmt;

use crate::wire::{CMD_ID, CMD_SIZE, JOINTS, KRL_SIZE, MSR_ID, MSR_SIZE, Reader, Writer};

/// Why bytes were not a datagram. Nothing from the network can panic the decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// Wrong length (short or trailing bytes).
    Length {
        /// Bytes expected.
        expected: usize,
        /// Bytes received.
        found: usize,
    },
    /// The `datagramId` field is not the expected one.
    DatagramId {
        /// Expected identifier.
        expected: u16,
        /// Received identifier.
        found: u16,
    },
    /// The `packetSize` field disagrees with the datagram's size.
    PacketSize {
        /// Expected size.
        expected: u16,
        /// Received field.
        found: u16,
    },
    /// An enumeration field holds a value with no meaning.
    Enum {
        /// The field.
        field: &'static str,
        /// Its value.
        value: u16,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::Length { expected, found } => {
                write!(f, "datagram of {found} bytes, expected {expected}")
            }
            DecodeError::DatagramId { expected, found } => {
                write!(f, "datagramId {found:#06x}, expected {expected:#06x}")
            }
            DecodeError::PacketSize { expected, found } => {
                write!(f, "packetSize {found}, expected {expected}")
            }
            DecodeError::Enum { field, value } => write!(f, "{field} = {value} is not defined"),
        }
    }
}

impl std::error::Error for DecodeError {}

/// The 8-byte header of both datagrams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Header {
    /// The sender's own counter, +1 per datagram, wrapping at 65535.
    pub send_seq: u16,
    /// Echo of the other side's `send_seq` in the last datagram received.
    pub refl_seq: u16,
    /// Datagram size, bytes.
    pub packet_size: u16,
    /// Datagram identifier.
    pub datagram_id: u16,
}

/// The KRL exchange block: `$FRI_TO_*` in a measurement, `$FRI_FRM_*` in a command.
/// Index 0 here is KRL index 1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Krl {
    /// REAL values.
    pub real: [f32; KRL_SIZE],
    /// INT values.
    pub int: [i32; KRL_SIZE],
    /// BOOL values, bit i is KRL index i + 1.
    pub bools: u16,
}

/// FRI state (`intf.state`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FriState {
    /// No interface active.
    #[default]
    Off,
    /// Monitor mode: data flows, commands are not executed.
    Monitor,
    /// Command mode: commands drive the robot.
    Command,
}

/// Communication quality (`intf.quality`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum Quality {
    /// Commanding not allowed.
    #[default]
    Unacceptable,
    /// Commanding allowed.
    Bad,
    /// Commanding allowed.
    Ok,
    /// Commanding allowed; what KRL programs wait for.
    Perfect,
}

/// Active control scheme (`robot.control`); KRL `$stiffness.strategy` is 10 times it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControlScheme {
    /// Any other controller.
    #[default]
    Other,
    /// Joint positions only.
    Position,
    /// Cartesian impedance (strategy 20).
    CartImp,
    /// Joint impedance (strategy 30); with zero stiffness and damping, torque control.
    JntImp,
}

macro_rules! wire_enum {
    ($ty:ty, $field:literal, $($variant:path = $value:literal),+) => {
        impl $ty {
            /// The value on the wire.
            pub fn to_wire(self) -> u16 {
                match self { $($variant => $value),+ }
            }
            /// From the value on the wire.
            pub fn from_wire(value: u16) -> Result<Self, DecodeError> {
                match value {
                    $($value => Ok($variant),)+
                    _ => Err(DecodeError::Enum { field: $field, value }),
                }
            }
        }
    };
}

wire_enum!(
    FriState,
    "intf.state",
    FriState::Off = 0,
    FriState::Monitor = 1,
    FriState::Command = 2
);
wire_enum!(
    Quality,
    "intf.quality",
    Quality::Unacceptable = 0,
    Quality::Bad = 1,
    Quality::Ok = 2,
    Quality::Perfect = 3
);
wire_enum!(
    ControlScheme,
    "robot.control",
    ControlScheme::Other = 0,
    ControlScheme::Position = 1,
    ControlScheme::CartImp = 2,
    ControlScheme::JntImp = 3
);

impl ControlScheme {
    /// KRL `$stiffness.strategy` for this scheme (10 x the FRI value).
    pub fn strategy(self) -> i32 {
        i32::from(self.to_wire()) * 10
    }
}

/// The controller's statistics over the last 100 datagrams (`intf.stat`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Statistics {
    /// Average rate of answers received (ideal 1).
    pub answer_rate: f32,
    /// Average latency, s.
    pub latency: f32,
    /// Average jitter, s.
    pub jitter: f32,
    /// Average rate of missing answers.
    pub miss_rate: f32,
    /// Total count of missing answers.
    pub miss_counter: u32,
}

/// Measurement datagram, KRC to remote (`tFriMsrData`, 916 bytes). Units as in fri.md
/// section 3: rad, m, Nm, N, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Header; `packet_size` 916 and `datagram_id` 0x2006 on the wire.
    pub header: Header,
    /// `$FRI_TO_REA/INT/BOOL`.
    pub krl: Krl,
    /// Controller time, s.
    pub timestamp: f32,
    /// FRI state.
    pub state: FriState,
    /// Communication quality.
    pub quality: Quality,
    /// Period of measurement datagrams, s.
    pub desired_msr_sample_time: f32,
    /// Period expected for commands, s.
    pub desired_cmd_sample_time: f32,
    /// Configured safety limits (the friStart scale).
    pub safety_limits: f32,
    /// Statistics.
    pub stats: Statistics,
    /// Drive power bits, one per drive; 0 = off.
    pub power: u16,
    /// Active control scheme.
    pub control: ControlScheme,
    /// Drive error bits; an error powers the drives off.
    pub error: u16,
    /// Drive warning bits.
    pub warning: u16,
    /// Drive temperatures.
    pub temperature: [f32; JOINTS],
    /// Measured joint angles, rad.
    pub msr_jnt_pos: [f32; JOINTS],
    /// Measured Cartesian frame, 3x4 row-major, m.
    pub msr_cart_pos: [f32; 12],
    /// The controller's own commanded joint angles, before FRI, rad.
    pub cmd_jnt_pos: [f32; JOINTS],
    /// Commanded joint offset due to FRI, rad.
    pub cmd_jnt_pos_fri_offset: [f32; JOINTS],
    /// The controller's commanded Cartesian frame, before FRI.
    pub cmd_cart_pos: [f32; 12],
    /// Commanded Cartesian frame due to FRI.
    pub cmd_cart_pos_fri_offset: [f32; 12],
    /// Measured joint torques, Nm.
    pub msr_jnt_trq: [f32; JOINTS],
    /// Estimated external joint torques, Nm.
    pub est_ext_jnt_trq: [f32; JOINTS],
    /// Estimated external TCP wrench, order Fx, Fy, Fz, Tz, Ty, Tx.
    pub est_ext_tcp_ft: [f32; 6],
    /// 6x7 Jacobian, row-major, rows X, Y, Z, Rz, Ry, Rx.
    pub jacobian: [f32; 42],
    /// 7x7 mass matrix, row-major, kg m^2.
    pub mass_matrix: [f32; 49],
    /// Gravity torques, Nm per joint.
    pub gravity: [f32; JOINTS],
}

impl Default for Measurement {
    fn default() -> Self {
        Self {
            header: Header::default(),
            krl: Krl::default(),
            timestamp: 0.0,
            state: FriState::default(),
            quality: Quality::default(),
            desired_msr_sample_time: 0.0,
            desired_cmd_sample_time: 0.0,
            safety_limits: 0.0,
            stats: Statistics::default(),
            power: 0,
            control: ControlScheme::default(),
            error: 0,
            warning: 0,
            temperature: [0.0; JOINTS],
            msr_jnt_pos: [0.0; JOINTS],
            msr_cart_pos: [0.0; 12],
            cmd_jnt_pos: [0.0; JOINTS],
            cmd_jnt_pos_fri_offset: [0.0; JOINTS],
            cmd_cart_pos: [0.0; 12],
            cmd_cart_pos_fri_offset: [0.0; 12],
            msr_jnt_trq: [0.0; JOINTS],
            est_ext_jnt_trq: [0.0; JOINTS],
            est_ext_tcp_ft: [0.0; 6],
            jacobian: [0.0; 42],
            mass_matrix: [0.0; 49],
            gravity: [0.0; JOINTS],
        }
    }
}

/// Command datagram, remote to KRC (`tFriCmdData`, 376 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Header; `packet_size` 376 and `datagram_id` 0x1005 on the wire.
    pub header: Header,
    /// `$FRI_FRM_REA/INT/BOOL`.
    pub krl: Krl,
    /// Which fields count (fri.md 5.6).
    pub flags: CmdFlags,
    /// Commanded joint angles, rad (absolute).
    pub jnt_pos: [f32; JOINTS],
    /// Commanded Cartesian frame, 3x4 row-major, m.
    pub cart_pos: [f32; 12],
    /// Additional joint torques, Nm.
    pub add_jnt_trq: [f32; JOINTS],
    /// Additional TCP wrench, order Fx, Fy, Fz, Tz, Ty, Tx.
    pub add_tcp_ft: [f32; 6],
    /// Joint stiffness, Nm/rad.
    pub jnt_stiffness: [f32; JOINTS],
    /// Joint damping, normalised.
    pub jnt_damping: [f32; JOINTS],
    /// Cartesian stiffness, order x, y, z (N/m), A, B, C (Nm/rad).
    pub cart_stiffness: [f32; 6],
    /// Cartesian damping, normalised, same order.
    pub cart_damping: [f32; 6],
}

/// The command flag bits (`cmd.cmdFlags`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CmdFlags(pub u32);

impl CmdFlags {
    /// `jnt_pos` counts.
    pub const JNTPOS: CmdFlags = CmdFlags(0x0001);
    /// `add_jnt_trq` counts.
    pub const JNTTRQ: CmdFlags = CmdFlags(0x0004);
    /// `jnt_stiffness` counts.
    pub const JNTSTIFF: CmdFlags = CmdFlags(0x0010);
    /// `jnt_damping` counts.
    pub const JNTDAMP: CmdFlags = CmdFlags(0x0020);
    /// `cart_pos` counts.
    pub const CARTPOS: CmdFlags = CmdFlags(0x0100);
    /// `add_tcp_ft` counts.
    pub const TCPFT: CmdFlags = CmdFlags(0x0400);
    /// `cart_stiffness` counts.
    pub const CARTSTIFF: CmdFlags = CmdFlags(0x1000);
    /// `cart_damping` counts.
    pub const CARTDAMP: CmdFlags = CmdFlags(0x2000);

    /// Whether every bit of `other` is set.
    pub fn contains(self, other: CmdFlags) -> bool {
        self.0 & other.0 == other.0
    }
}

impl std::ops::BitOr for CmdFlags {
    type Output = CmdFlags;
    fn bitor(self, rhs: CmdFlags) -> CmdFlags {
        CmdFlags(self.0 | rhs.0)
    }
}

fn read_header(r: &mut Reader<'_>, size: usize, id: u16) -> Result<Header, DecodeError> {
    let header = Header {
        send_seq: r.u16(),
        refl_seq: r.u16(),
        packet_size: r.u16(),
        datagram_id: r.u16(),
    };
    if header.datagram_id != id {
        return Err(DecodeError::DatagramId {
            expected: id,
            found: header.datagram_id,
        });
    }
    if usize::from(header.packet_size) != size {
        return Err(DecodeError::PacketSize {
            expected: size as u16,
            found: header.packet_size,
        });
    }
    Ok(header)
}

fn read_krl(r: &mut Reader<'_>) -> Krl {
    let real = r.f32s();
    let int = r.i32s();
    let bools = r.u16();
    let _fill = r.u16();
    Krl { real, int, bools }
}

fn write_header(w: &mut Writer<'_>, h: &Header, size: usize, id: u16) {
    w.u16(h.send_seq);
    w.u16(h.refl_seq);
    w.u16(size as u16);
    w.u16(id);
}

fn write_krl(w: &mut Writer<'_>, k: &Krl) {
    w.f32s(&k.real);
    w.i32s(&k.int);
    w.u16(k.bools);
    w.u16(0);
}

fn check_len(bytes: &[u8], size: usize) -> Result<(), DecodeError> {
    if bytes.len() == size {
        Ok(())
    } else {
        Err(DecodeError::Length {
            expected: size,
            found: bytes.len(),
        })
    }
}

impl Measurement {
    /// Decodes a measurement datagram: exactly 916 bytes, ID 0x2006, packetSize 916, and
    /// defined enumeration values. Non-finite floats are passed through (the bridge's
    /// supervisor judges values; the codec judges form).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        check_len(bytes, MSR_SIZE)?;
        let mut r = Reader::new(bytes);
        let header = read_header(&mut r, MSR_SIZE, MSR_ID)?;
        let krl = read_krl(&mut r);
        let timestamp = r.f32();
        let state = FriState::from_wire(r.u16())?;
        let quality = Quality::from_wire(r.u16())?;
        let m = Measurement {
            header,
            krl,
            timestamp,
            state,
            quality,
            desired_msr_sample_time: r.f32(),
            desired_cmd_sample_time: r.f32(),
            safety_limits: r.f32(),
            stats: Statistics {
                answer_rate: r.f32(),
                latency: r.f32(),
                jitter: r.f32(),
                miss_rate: r.f32(),
                miss_counter: r.u32(),
            },
            power: r.u16(),
            control: ControlScheme::from_wire(r.u16())?,
            error: r.u16(),
            warning: r.u16(),
            temperature: r.f32s(),
            msr_jnt_pos: r.f32s(),
            msr_cart_pos: r.f32s(),
            cmd_jnt_pos: r.f32s(),
            cmd_jnt_pos_fri_offset: r.f32s(),
            cmd_cart_pos: r.f32s(),
            cmd_cart_pos_fri_offset: r.f32s(),
            msr_jnt_trq: r.f32s(),
            est_ext_jnt_trq: r.f32s(),
            est_ext_tcp_ft: r.f32s(),
            jacobian: r.f32s(),
            mass_matrix: r.f32s(),
            gravity: r.f32s(),
        };
        debug_assert_eq!(r.position(), MSR_SIZE);
        Ok(m)
    }

    /// Encodes into `buf` (916 bytes), writing packetSize and datagramId itself.
    pub fn encode(&self, buf: &mut [u8; MSR_SIZE]) {
        let mut w = Writer::new(buf);
        write_header(&mut w, &self.header, MSR_SIZE, MSR_ID);
        write_krl(&mut w, &self.krl);
        w.f32(self.timestamp);
        w.u16(self.state.to_wire());
        w.u16(self.quality.to_wire());
        w.f32(self.desired_msr_sample_time);
        w.f32(self.desired_cmd_sample_time);
        w.f32(self.safety_limits);
        w.f32(self.stats.answer_rate);
        w.f32(self.stats.latency);
        w.f32(self.stats.jitter);
        w.f32(self.stats.miss_rate);
        w.u32(self.stats.miss_counter);
        w.u16(self.power);
        w.u16(self.control.to_wire());
        w.u16(self.error);
        w.u16(self.warning);
        w.f32s(&self.temperature);
        w.f32s(&self.msr_jnt_pos);
        w.f32s(&self.msr_cart_pos);
        w.f32s(&self.cmd_jnt_pos);
        w.f32s(&self.cmd_jnt_pos_fri_offset);
        w.f32s(&self.cmd_cart_pos);
        w.f32s(&self.cmd_cart_pos_fri_offset);
        w.f32s(&self.msr_jnt_trq);
        w.f32s(&self.est_ext_jnt_trq);
        w.f32s(&self.est_ext_tcp_ft);
        w.f32s(&self.jacobian);
        w.f32s(&self.mass_matrix);
        w.f32s(&self.gravity);
        debug_assert_eq!(w.position(), MSR_SIZE);
    }
}

impl Command {
    /// Decodes a command datagram: exactly 376 bytes, ID 0x1005, packetSize 376.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        check_len(bytes, CMD_SIZE)?;
        let mut r = Reader::new(bytes);
        let header = read_header(&mut r, CMD_SIZE, CMD_ID)?;
        let c = Command {
            header,
            krl: read_krl(&mut r),
            flags: CmdFlags(r.u32()),
            jnt_pos: r.f32s(),
            cart_pos: r.f32s(),
            add_jnt_trq: r.f32s(),
            add_tcp_ft: r.f32s(),
            jnt_stiffness: r.f32s(),
            jnt_damping: r.f32s(),
            cart_stiffness: r.f32s(),
            cart_damping: r.f32s(),
        };
        debug_assert_eq!(r.position(), CMD_SIZE);
        Ok(c)
    }

    /// Encodes into `buf` (376 bytes), writing packetSize and datagramId itself.
    pub fn encode(&self, buf: &mut [u8; CMD_SIZE]) {
        let mut w = Writer::new(buf);
        write_header(&mut w, &self.header, CMD_SIZE, CMD_ID);
        write_krl(&mut w, &self.krl);
        w.u32(self.flags.0);
        w.f32s(&self.jnt_pos);
        w.f32s(&self.cart_pos);
        w.f32s(&self.add_jnt_trq);
        w.f32s(&self.add_tcp_ft);
        w.f32s(&self.jnt_stiffness);
        w.f32s(&self.jnt_damping);
        w.f32s(&self.cart_stiffness);
        w.f32s(&self.cart_damping);
        debug_assert_eq!(w.position(), CMD_SIZE);
    }
}
