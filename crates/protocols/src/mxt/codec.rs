//! Byte layout of `MXTCMD`: exact offsets, little-endian, natural alignment.

use super::{
    Command, DataType, IoType, Layout, MelfaPose, MxtError, PACKET_LEN, Packet, Slot, SlotData,
};

/// Offsets of the fields (`sizeof` and `offsetof` of the C struct with natural alignment; they
/// match the explicit `reserve` fields of Mitsubishi's `rt_exc_def.hpp`).
mod off {
    pub const COMMAND: usize = 0;
    pub const SEND_TYPE: usize = 2;
    pub const RECV_TYPE: usize = 4;
    pub const DAT: usize = 8;
    pub const SEND_IO_TYPE: usize = 48;
    pub const RECV_IO_TYPE: usize = 50;
    pub const BIT_TOP: usize = 52;
    pub const BIT_MASK: usize = 54;
    pub const IO_DATA: usize = 56;
    pub const T_COUNT: usize = 58;
    pub const C_COUNT: usize = 60;
    /// `RecvType1`, `RecvType2`, `RecvType3`; each slot's 40 data bytes start 4 later.
    pub const EXTRA: [usize; 3] = [64, 108, 152];
}
const SLOT_LEN: usize = 40;

fn u16_at(b: &[u8; PACKET_LEN], at: usize) -> u16 {
    let mut v = [0u8; 2];
    if let Some(s) = b.get(at..at + 2) {
        v.copy_from_slice(s);
    }
    u16::from_le_bytes(v)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut v = [0u8; 4];
    if let Some(s) = b.get(at..at + 4) {
        v.copy_from_slice(s);
    }
    u32::from_le_bytes(v)
}

fn put(b: &mut [u8; PACKET_LEN], at: usize, bytes: &[u8]) {
    if let Some(dst) = b.get_mut(at..at + bytes.len()) {
        dst.copy_from_slice(bytes);
    }
}

/// Decodes one datagram, which must be exactly 196 bytes. Reserve fields are ignored; a POSE or
/// JOINT slot with a NaN or infinite value is refused.
pub fn decode(datagram: &[u8]) -> Result<Packet, MxtError> {
    let b: &[u8; PACKET_LEN] = match datagram.len() {
        n if n < PACKET_LEN => return Err(MxtError::Truncated(n)),
        n if n > PACKET_LEN => return Err(MxtError::Oversize(n)),
        _ => datagram
            .try_into()
            .map_err(|_| MxtError::Truncated(datagram.len()))?,
    };
    let mut extra = [Slot::NULL; 3];
    for (slot, at) in extra.iter_mut().zip(off::EXTRA) {
        *slot = decode_slot(b, u16_at(b, at), at + 4)?;
    }
    Ok(Packet {
        command: Command::from_id(u16_at(b, off::COMMAND))?,
        dat: decode_slot(b, u16_at(b, off::SEND_TYPE), off::DAT)?,
        recv_type: DataType::from_id(u16_at(b, off::RECV_TYPE))?,
        send_io_type: IoType::from_id(u16_at(b, off::SEND_IO_TYPE))?,
        recv_io_type: IoType::from_id(u16_at(b, off::RECV_IO_TYPE))?,
        bit_top: u16_at(b, off::BIT_TOP),
        bit_mask: u16_at(b, off::BIT_MASK),
        io_data: u16_at(b, off::IO_DATA),
        t_count: u16_at(b, off::T_COUNT),
        c_count: u32_at(b, off::C_COUNT),
        extra,
    })
}

fn decode_slot(b: &[u8; PACKET_LEN], type_id: u16, at: usize) -> Result<Slot, MxtError> {
    let data_type = DataType::from_id(type_id)?;
    let raw = b.get(at..at + SLOT_LEN).unwrap_or(&[]);
    let word = |i: usize| u32_at(raw, 4 * i);
    let real = |i: usize| f64::from(f32::from_bits(word(i)));
    let data = match data_type.layout() {
        Layout::Null => SlotData::Null,
        Layout::Pose => SlotData::Pose(MelfaPose {
            xyz_mm: [real(0), real(1), real(2)],
            abc_rad: [real(3), real(4), real(5)],
            l1_l2: [real(6), real(7)],
            flags: [word(8), word(9)],
        }),
        Layout::Joint => SlotData::Joint(std::array::from_fn(real)),
        Layout::Pulse => SlotData::Pulse(std::array::from_fn(|i| word(i) as i32)),
    };
    check_finite(data_type, &data)?;
    Ok(Slot { data_type, data })
}

fn check_finite(data_type: DataType, data: &SlotData) -> Result<(), MxtError> {
    let ok = match data {
        SlotData::Pose(p) => p
            .xyz_mm
            .iter()
            .chain(&p.abc_rad)
            .chain(&p.l1_l2)
            .all(|v| fits_f32(*v)),
        SlotData::Joint(j) => j.iter().all(|v| fits_f32(*v)),
        SlotData::Null | SlotData::Pulse(_) => true,
    };
    if ok {
        Ok(())
    } else {
        Err(MxtError::NonFinite(data_type))
    }
}

/// Finite and still finite as f32.
fn fits_f32(v: f64) -> bool {
    v.is_finite() && (v as f32).is_finite()
}

/// Encodes `packet` into 196 bytes. Refuses a slot whose data do not match its type id, and
/// NaN or infinite values (or values too large for f32).
pub fn encode(packet: &Packet) -> Result<[u8; PACKET_LEN], MxtError> {
    let mut b = [0u8; PACKET_LEN];
    put(&mut b, off::COMMAND, &packet.command.id().to_le_bytes());
    put(
        &mut b,
        off::SEND_TYPE,
        &packet.dat.data_type.id().to_le_bytes(),
    );
    put(&mut b, off::RECV_TYPE, &packet.recv_type.id().to_le_bytes());
    encode_slot(&mut b, &packet.dat, off::DAT)?;
    put(
        &mut b,
        off::SEND_IO_TYPE,
        &packet.send_io_type.id().to_le_bytes(),
    );
    put(
        &mut b,
        off::RECV_IO_TYPE,
        &packet.recv_io_type.id().to_le_bytes(),
    );
    put(&mut b, off::BIT_TOP, &packet.bit_top.to_le_bytes());
    put(&mut b, off::BIT_MASK, &packet.bit_mask.to_le_bytes());
    put(&mut b, off::IO_DATA, &packet.io_data.to_le_bytes());
    put(&mut b, off::T_COUNT, &packet.t_count.to_le_bytes());
    put(&mut b, off::C_COUNT, &packet.c_count.to_le_bytes());
    for (slot, at) in packet.extra.iter().zip(off::EXTRA) {
        put(&mut b, at, &slot.data_type.id().to_le_bytes());
        encode_slot(&mut b, slot, at + 4)?;
    }
    Ok(b)
}

fn encode_slot(b: &mut [u8; PACKET_LEN], slot: &Slot, at: usize) -> Result<(), MxtError> {
    check_finite(slot.data_type, &slot.data)?;
    let mut words = [0u32; 10];
    match (slot.data_type.layout(), &slot.data) {
        (Layout::Null, SlotData::Null) => {}
        (Layout::Pose, SlotData::Pose(p)) => {
            let reals = p.xyz_mm.iter().chain(&p.abc_rad).chain(&p.l1_l2);
            for (w, v) in words.iter_mut().zip(reals) {
                *w = (*v as f32).to_bits();
            }
            words[8] = p.flags[0];
            words[9] = p.flags[1];
        }
        (Layout::Joint, SlotData::Joint(j)) => {
            for (w, v) in words.iter_mut().zip(j) {
                *w = (*v as f32).to_bits();
            }
        }
        (Layout::Pulse, SlotData::Pulse(p)) => {
            for (w, v) in words.iter_mut().zip(p) {
                *w = *v as u32;
            }
        }
        _ => return Err(MxtError::MismatchedData(slot.data_type)),
    }
    for (i, w) in words.iter().enumerate() {
        put(b, at + 4 * i, &w.to_le_bytes());
    }
    Ok(())
}
