//! The wire format field by field (fri.md sections 3-5), round trips and hostile input.
#![allow(clippy::field_reassign_with_default)] // field-by-field markers read best as assignments

use fri::{
    CMD_SIZE, CmdFlags, Command, ControlScheme, DecodeError, FriState, MSR_SIZE, Measurement,
    Quality,
};
use proptest::prelude::*;

fn f32_at(buf: &[u8], offset: usize) -> f32 {
    f32::from_le_bytes(buf[offset..offset + 4].try_into().unwrap())
}
fn u16_at(buf: &[u8], offset: usize) -> u16 {
    u16::from_le_bytes(buf[offset..offset + 2].try_into().unwrap())
}
fn u32_at(buf: &[u8], offset: usize) -> u32 {
    u32::from_le_bytes(buf[offset..offset + 4].try_into().unwrap())
}

/// A measurement whose every field holds a distinct marker value.
fn marked_measurement() -> Measurement {
    let mut m = Measurement::default();
    m.header.send_seq = 0x1234;
    m.header.refl_seq = 0x5678;
    m.krl.real = std::array::from_fn(|i| 100.0 + i as f32);
    m.krl.int = std::array::from_fn(|i| -200 - i as i32);
    m.krl.bools = 0xA5A5;
    m.timestamp = 3.5;
    m.state = FriState::Command;
    m.quality = Quality::Ok;
    m.desired_msr_sample_time = 0.002;
    m.desired_cmd_sample_time = 0.003;
    m.safety_limits = 1.0;
    m.stats.answer_rate = 0.9;
    m.stats.latency = 0.0004;
    m.stats.jitter = 0.0001;
    m.stats.miss_rate = 0.1;
    m.stats.miss_counter = 77;
    m.power = 0x7F;
    m.control = ControlScheme::CartImp;
    m.error = 0x0003;
    m.warning = 0x0010;
    m.temperature = std::array::from_fn(|i| 30.0 + i as f32);
    m.msr_jnt_pos = std::array::from_fn(|i| 0.1 * (i + 1) as f32);
    m.msr_cart_pos = std::array::from_fn(|i| 1.0 + i as f32);
    m.cmd_jnt_pos = std::array::from_fn(|i| 0.2 * (i + 1) as f32);
    m.cmd_jnt_pos_fri_offset = std::array::from_fn(|i| 0.01 * (i + 1) as f32);
    m.cmd_cart_pos = std::array::from_fn(|i| 20.0 + i as f32);
    m.cmd_cart_pos_fri_offset = std::array::from_fn(|i| 40.0 + i as f32);
    m.msr_jnt_trq = std::array::from_fn(|i| 5.0 + i as f32);
    m.est_ext_jnt_trq = std::array::from_fn(|i| -5.0 - i as f32);
    m.est_ext_tcp_ft = [1.0, 2.0, 3.0, 30.0, 20.0, 10.0];
    m.jacobian = std::array::from_fn(|i| 1000.0 + i as f32);
    m.mass_matrix = std::array::from_fn(|i| 2000.0 + i as f32);
    m.gravity = std::array::from_fn(|i| 3000.0 + i as f32);
    m
}

#[test]
fn measurement_fields_sit_at_the_offsets_of_section_3() {
    let m = marked_measurement();
    let mut buf = [0u8; MSR_SIZE];
    m.encode(&mut buf);
    assert_eq!(u16_at(&buf, 0), 0x1234);
    assert_eq!(u16_at(&buf, 2), 0x5678);
    assert_eq!(u16_at(&buf, 4), 916);
    assert_eq!(u16_at(&buf, 6), 0x2006);
    assert_eq!(f32_at(&buf, 8), 100.0);
    assert_eq!(f32_at(&buf, 8 + 15 * 4), 115.0);
    assert_eq!(i32::from_le_bytes(buf[72..76].try_into().unwrap()), -200);
    assert_eq!(u16_at(&buf, 136), 0xA5A5);
    assert_eq!(u16_at(&buf, 138), 0);
    assert_eq!(f32_at(&buf, 140), 3.5);
    assert_eq!(u16_at(&buf, 144), 2);
    assert_eq!(u16_at(&buf, 146), 2);
    assert_eq!(f32_at(&buf, 148), 0.002);
    assert_eq!(f32_at(&buf, 152), 0.003);
    assert_eq!(f32_at(&buf, 156), 1.0);
    assert_eq!(f32_at(&buf, 160), 0.9);
    assert_eq!(f32_at(&buf, 164), 0.0004);
    assert_eq!(f32_at(&buf, 168), 0.0001);
    assert_eq!(f32_at(&buf, 172), 0.1);
    assert_eq!(u32_at(&buf, 176), 77);
    assert_eq!(u16_at(&buf, 180), 0x7F);
    assert_eq!(u16_at(&buf, 182), 2);
    assert_eq!(u16_at(&buf, 184), 3);
    assert_eq!(u16_at(&buf, 186), 0x10);
    assert_eq!(f32_at(&buf, 188), 30.0);
    assert_eq!(f32_at(&buf, 216), 0.1);
    assert_eq!(f32_at(&buf, 244), 1.0);
    assert_eq!(f32_at(&buf, 244 + 11 * 4), 12.0);
    assert_eq!(f32_at(&buf, 292), 0.2);
    assert_eq!(f32_at(&buf, 320), 0.01);
    assert_eq!(f32_at(&buf, 348), 20.0);
    assert_eq!(f32_at(&buf, 396), 40.0);
    assert_eq!(f32_at(&buf, 444), 5.0);
    assert_eq!(f32_at(&buf, 472), -5.0);
    assert_eq!(f32_at(&buf, 500), 1.0);
    assert_eq!(f32_at(&buf, 500 + 3 * 4), 30.0); // Tz
    assert_eq!(f32_at(&buf, 524), 1000.0);
    assert_eq!(f32_at(&buf, 524 + 41 * 4), 1041.0);
    assert_eq!(f32_at(&buf, 692), 2000.0);
    assert_eq!(f32_at(&buf, 692 + 48 * 4), 2048.0);
    assert_eq!(f32_at(&buf, 888), 3000.0);
    assert_eq!(f32_at(&buf, 912), 3006.0);
    assert_eq!(
        Measurement::decode(&buf).unwrap(),
        Measurement {
            header: fri::Header {
                packet_size: 916,
                datagram_id: 0x2006,
                ..m.header
            },
            ..m
        }
    );
}

#[test]
fn command_fields_sit_at_the_offsets_of_section_4() {
    let mut c = Command::default();
    c.header.send_seq = 7;
    c.header.refl_seq = 9;
    c.krl.int[0] = 1;
    c.flags = CmdFlags::JNTPOS | CmdFlags::JNTTRQ | CmdFlags::JNTSTIFF | CmdFlags::JNTDAMP;
    c.jnt_pos = std::array::from_fn(|i| 0.5 + i as f32);
    c.cart_pos = std::array::from_fn(|i| 10.0 + i as f32);
    c.add_jnt_trq = std::array::from_fn(|i| 20.0 + i as f32);
    c.add_tcp_ft = std::array::from_fn(|i| 30.0 + i as f32);
    c.jnt_stiffness = std::array::from_fn(|i| 40.0 + i as f32);
    c.jnt_damping = std::array::from_fn(|i| 50.0 + i as f32);
    c.cart_stiffness = std::array::from_fn(|i| 60.0 + i as f32);
    c.cart_damping = std::array::from_fn(|i| 70.0 + i as f32);
    let mut buf = [0u8; CMD_SIZE];
    c.encode(&mut buf);
    assert_eq!(
        (
            u16_at(&buf, 0),
            u16_at(&buf, 2),
            u16_at(&buf, 4),
            u16_at(&buf, 6)
        ),
        (7, 9, 376, 0x1005)
    );
    assert_eq!(i32::from_le_bytes(buf[72..76].try_into().unwrap()), 1);
    assert_eq!(u32_at(&buf, 140), 0x0035);
    assert_eq!(f32_at(&buf, 144), 0.5);
    assert_eq!(f32_at(&buf, 172), 10.0);
    assert_eq!(f32_at(&buf, 220), 20.0);
    assert_eq!(f32_at(&buf, 248), 30.0);
    assert_eq!(f32_at(&buf, 272), 40.0);
    assert_eq!(f32_at(&buf, 300), 50.0);
    assert_eq!(f32_at(&buf, 328), 60.0);
    assert_eq!(f32_at(&buf, 352), 70.0);
    assert_eq!(f32_at(&buf, 372), 75.0);
    let back = Command::decode(&buf).unwrap();
    assert_eq!(back.flags, c.flags);
    assert_eq!(back.cart_damping, c.cart_damping);
}

#[test]
fn decoding_rejects_wrong_form_with_typed_errors() {
    let mut buf = [0u8; MSR_SIZE];
    marked_measurement().encode(&mut buf);
    assert_eq!(
        Measurement::decode(&buf[..915]),
        Err(DecodeError::Length {
            expected: 916,
            found: 915
        })
    );
    let mut long = buf.to_vec();
    long.push(0);
    assert_eq!(
        Measurement::decode(&long),
        Err(DecodeError::Length {
            expected: 916,
            found: 917
        })
    );
    let mut bad = buf;
    bad[6] = 0x05;
    bad[7] = 0x10;
    assert_eq!(
        Measurement::decode(&bad),
        Err(DecodeError::DatagramId {
            expected: 0x2006,
            found: 0x1005
        })
    );
    let mut bad = buf;
    bad[4] = 0;
    assert!(matches!(
        Measurement::decode(&bad),
        Err(DecodeError::PacketSize { expected: 916, .. })
    ));
    let mut bad = buf;
    bad[144] = 9;
    assert_eq!(
        Measurement::decode(&bad),
        Err(DecodeError::Enum {
            field: "intf.state",
            value: 9
        })
    );
    let mut bad = buf;
    bad[182] = 4;
    assert_eq!(
        Measurement::decode(&bad),
        Err(DecodeError::Enum {
            field: "robot.control",
            value: 4
        })
    );
    // A command is not a measurement and vice versa.
    let mut cmd = [0u8; CMD_SIZE];
    Command::default().encode(&mut cmd);
    assert!(Measurement::decode(&cmd).is_err());
    assert!(Command::decode(&buf).is_err());
    assert_eq!(
        DecodeError::Length {
            expected: 916,
            found: 915
        }
        .to_string(),
        "datagram of 915 bytes, expected 916"
    );
}

fn finite() -> impl Strategy<Value = f32> {
    -1e6f32..1e6f32
}

prop_compose! {
    fn arb_measurement()(
        seq in any::<(u16, u16)>(),
        state in 0u16..3, quality in 0u16..4, control in 0u16..4,
        power in any::<u16>(), error in any::<u16>(),
        ints in prop::array::uniform16(any::<i32>()),
        reals in prop::array::uniform16(finite()),
        jac in prop::collection::vec(finite(), 42),
        mass in prop::collection::vec(finite(), 49),
        joints in prop::array::uniform7(finite()),
        frame in prop::collection::vec(finite(), 12),
        wrench in prop::array::uniform6(finite()),
        misc in prop::array::uniform4(finite()),
    ) -> Measurement {
        let mut m = Measurement::default();
        m.header = fri::Header { send_seq: seq.0, refl_seq: seq.1, packet_size: 916, datagram_id: 0x2006 };
        m.state = FriState::from_wire(state).unwrap();
        m.quality = Quality::from_wire(quality).unwrap();
        m.control = ControlScheme::from_wire(control).unwrap();
        m.power = power;
        m.error = error;
        m.krl.int = ints;
        m.krl.real = reals;
        m.jacobian.copy_from_slice(&jac);
        m.mass_matrix.copy_from_slice(&mass);
        m.msr_jnt_pos = joints;
        m.cmd_jnt_pos_fri_offset = joints;
        m.msr_cart_pos.copy_from_slice(&frame);
        m.est_ext_tcp_ft = wrench;
        m.timestamp = misc[0];
        m.stats.latency = misc[1];
        m.gravity[3] = misc[2];
        m.temperature[6] = misc[3];
        m
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn measurement_round_trips(m in arb_measurement()) {
        let mut buf = [0u8; MSR_SIZE];
        m.encode(&mut buf);
        prop_assert_eq!(Measurement::decode(&buf).unwrap(), m);
    }

    #[test]
    fn command_round_trips(
        seq in any::<(u16, u16)>(), flags in any::<u32>(),
        a in prop::array::uniform7(finite()), b in prop::collection::vec(finite(), 12),
        c in prop::array::uniform6(finite()), ints in prop::array::uniform16(any::<i32>()),
    ) {
        let mut cmd = Command::default();
        cmd.header = fri::Header { send_seq: seq.0, refl_seq: seq.1, packet_size: 376, datagram_id: 0x1005 };
        cmd.flags = CmdFlags(flags);
        cmd.jnt_pos = a;
        cmd.add_jnt_trq = a;
        cmd.cart_pos.copy_from_slice(&b);
        cmd.cart_stiffness = c;
        cmd.add_tcp_ft = c;
        cmd.krl.int = ints;
        let mut buf = [0u8; CMD_SIZE];
        cmd.encode(&mut buf);
        prop_assert_eq!(Command::decode(&buf).unwrap(), cmd);
    }

    /// Nothing panics on any byte string, of any length.
    #[test]
    fn any_bytes_decode_without_panicking(bytes in prop::collection::vec(any::<u8>(), 0..1200)) {
        let _ = Measurement::decode(&bytes);
        let _ = Command::decode(&bytes);
    }

    /// Right-sized garbage with a valid header either fails on an undefined enumeration
    /// value, naming the field at its fri.md offset, or decodes into a measurement that
    /// encodes back to the very same 916 bytes but the padding (no field is dropped, moved or
    /// normalised).
    #[test]
    fn right_sized_garbage_fails_on_an_enum_or_round_trips_bit_for_bit(
        mut bytes in prop::collection::vec(any::<u8>(), 916),
        defined in any::<bool>(),
    ) {
        bytes[4..6].copy_from_slice(&916u16.to_le_bytes());
        bytes[6..8].copy_from_slice(&0x2006u16.to_le_bytes());
        if defined {
            // fri.md 3 and 5.3-5.5: intf.state at 144 (0..=2), intf.quality at 146 (0..=3),
            // robot.control at 182 (0..=3).
            let v = u16::from(bytes[144]) % 3;
            bytes[144..146].copy_from_slice(&v.to_le_bytes());
            let v = u16::from(bytes[146]) % 4;
            bytes[146..148].copy_from_slice(&v.to_le_bytes());
            let v = u16::from(bytes[182]) % 4;
            bytes[182..184].copy_from_slice(&v.to_le_bytes());
        }
        match Measurement::decode(&bytes) {
            Ok(m) => {
                let mut back = [0u8; 916];
                m.encode(&mut back);
                // Except krl.fill (138..140), padding, which is written as zero.
                prop_assert_eq!(&back[138..140], &[0u8, 0][..]);
                bytes[138..140].fill(0);
                prop_assert_eq!(&back[..], &bytes[..]);
            }
            Err(e) => {
                prop_assert!(!defined, "{e}");
                let is_enum = matches!(e, DecodeError::Enum { .. });
                prop_assert!(is_enum, "{e}");
            }
        }
    }
}
