//! Host commands and their framing: the COMM link parameters, the two command forms, the
//! session's commands and the TX/BX reply options.

use super::{Cursor, NdiError, crc16, parse_hex, push_hex};

/// Longest command line accepted, CR included (PVWR is 144 bytes).
pub const MAX_COMMAND: usize = 256;

/// `CMD:args` + CRC (the form ndicapi sends) or `CMD args` without CRC (sawNDITracker).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Framing {
    Crc,
    Space,
}

/// COMM baud digit (ndicapi's `ndiCOMMHelper`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Baud {
    B9600,
    B14400,
    B19200,
    B38400,
    B57600,
    B115200,
    B921600,
    B1228739,
    B230400,
}

const BAUDS: [(Baud, u8, u32); 9] = [
    (Baud::B9600, b'0', 9600),
    (Baud::B14400, b'1', 14400),
    (Baud::B19200, b'2', 19200),
    (Baud::B38400, b'3', 38400),
    (Baud::B57600, b'4', 57600),
    (Baud::B115200, b'5', 115_200),
    (Baud::B921600, b'6', 921_600),
    (Baud::B1228739, b'7', 1_228_739),
    (Baud::B230400, b'A', 230_400),
];

impl Baud {
    pub fn bits_per_second(self) -> u32 {
        BAUDS.iter().find(|b| b.0 == self).map_or(9600, |b| b.2)
    }
    fn digit(self) -> u8 {
        BAUDS.iter().find(|b| b.0 == self).map_or(b'0', |b| b.1)
    }
    fn from_digit(d: u8) -> Option<Self> {
        BAUDS
            .iter()
            .find(|b| b.1 == d.to_ascii_uppercase())
            .map(|b| b.0)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Parity {
    None,
    Odd,
    Even,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StopBits {
    One,
    Two,
}

/// The five COMM digits: baud, data bits (8 or 7), parity, stop bits, handshake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CommSettings {
    pub baud: Baud,
    pub seven_data_bits: bool,
    pub parity: Parity,
    pub stop_bits: StopBits,
    pub handshake: bool,
}

impl CommSettings {
    /// Power-up and post-reset setting: 9600 8N1, no handshake.
    pub const DEFAULT: CommSettings = CommSettings {
        baud: Baud::B9600,
        seven_data_bits: false,
        parity: Parity::None,
        stop_bits: StopBits::One,
        handshake: false,
    };

    /// `COMM:50000`: 115200 8N1, no handshake (scikit-surgerynditracker).
    pub const FAST: CommSettings = CommSettings {
        baud: Baud::B115200,
        ..Self::DEFAULT
    };

    fn digits(&self) -> [u8; 5] {
        let parity = match self.parity {
            Parity::None => b'0',
            Parity::Odd => b'1',
            Parity::Even => b'2',
        };
        let stop = if self.stop_bits == StopBits::Two {
            b'1'
        } else {
            b'0'
        };
        let bit = |b: bool| if b { b'1' } else { b'0' };
        [
            self.baud.digit(),
            bit(self.seven_data_bits),
            parity,
            stop,
            bit(self.handshake),
        ]
    }

    fn parse(d: &[u8]) -> Result<Self, NdiError> {
        let bad = NdiError::InvalidArgument("COMM digits");
        let [b, data, parity, stop, hs] = <[u8; 5]>::try_from(d).map_err(|_| bad.clone())?;
        let flag = |c: u8| match c {
            b'0' => Ok(false),
            b'1' => Ok(true),
            _ => Err(bad.clone()),
        };
        Ok(Self {
            baud: Baud::from_digit(b).ok_or(bad.clone())?,
            seven_data_bits: flag(data)?,
            parity: match parity {
                b'0' => Parity::None,
                b'1' => Parity::Odd,
                b'2' => Parity::Even,
                _ => return Err(bad),
            },
            stop_bits: if flag(stop)? {
                StopBits::Two
            } else {
                StopBits::One
            },
            handshake: flag(hs)?,
        })
    }
}

/// `PHSR` filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PhsrFilter {
    /// 00: all allocated handles.
    All,
    /// 01: handles to be freed.
    ToFree,
    /// 02: occupied, not initialized.
    ToInitialize,
    /// 03: initialized, not enabled.
    ToEnable,
    /// 04: enabled.
    Enabled,
}

const PHSR_FILTERS: [PhsrFilter; 5] = [
    PhsrFilter::All,
    PhsrFilter::ToFree,
    PhsrFilter::ToInitialize,
    PhsrFilter::ToEnable,
    PhsrFilter::Enabled,
];

impl PhsrFilter {
    pub fn code(self) -> u8 {
        PHSR_FILTERS.iter().position(|f| *f == self).unwrap_or(0) as u8
    }
}

/// Tracking priority of `PENA`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Priority {
    Static,
    Dynamic,
    ButtonBox,
}

impl Priority {
    fn letter(self) -> u8 {
        match self {
            Priority::Static => b'S',
            Priority::Dynamic => b'D',
            Priority::ButtonBox => b'B',
        }
    }
}

/// TX/BX reply option bits (ndicapi's `NDI_XFORMS_AND_STATUS` ... defines).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ReplyOptions(pub u16);

impl ReplyOptions {
    pub const TRANSFORMS: u16 = 0x0001;
    pub const TOOL_INFO: u16 = 0x0002;
    pub const SINGLE_STRAY: u16 = 0x0004;
    pub const TOOL_MARKERS: u16 = 0x0008;
    pub const OUT_OF_VOLUME: u16 = 0x0800;
    pub const PASSIVE_STRAYS: u16 = 0x1000;
    /// `0801`, the options sksurgery and sawNDITracker use.
    pub const DEFAULT: ReplyOptions = ReplyOptions(0x0801);
}

/// The commands of the session sequence plus `APIREV`, `VER`, `BEEP`, `PHF`, `PDIS`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Init,
    Comm(CommSettings),
    Apirev,
    Ver(u8),
    Beep(u8),
    Phsr(PhsrFilter),
    /// `PHRQ` with its 14-character device/type/port pattern, e.g. `*********1****` (passive).
    Phrq([u8; 14]),
    /// ROM upload: 64 bytes at `address` for `handle`.
    Pvwr {
        handle: u8,
        address: u16,
        data: [u8; 64],
    },
    Phf(u8),
    Pinit(u8),
    Pena {
        handle: u8,
        priority: Priority,
    },
    Pdis(u8),
    Tstart,
    Tstop,
    Bx(ReplyOptions),
    Tx(ReplyOptions),
}

/// [`Command`] without its arguments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CommandKind {
    Init,
    Comm,
    Apirev,
    Ver,
    Beep,
    Phsr,
    Phrq,
    Pvwr,
    Phf,
    Pinit,
    Pena,
    Pdis,
    Tstart,
    Tstop,
    Bx,
    Tx,
}

const NAMES: [(CommandKind, &str); 16] = [
    (CommandKind::Init, "INIT"),
    (CommandKind::Comm, "COMM"),
    (CommandKind::Apirev, "APIREV"),
    (CommandKind::Ver, "VER"),
    (CommandKind::Beep, "BEEP"),
    (CommandKind::Phsr, "PHSR"),
    (CommandKind::Phrq, "PHRQ"),
    (CommandKind::Pvwr, "PVWR"),
    (CommandKind::Phf, "PHF"),
    (CommandKind::Pinit, "PINIT"),
    (CommandKind::Pena, "PENA"),
    (CommandKind::Pdis, "PDIS"),
    (CommandKind::Tstart, "TSTART"),
    (CommandKind::Tstop, "TSTOP"),
    (CommandKind::Bx, "BX"),
    (CommandKind::Tx, "TX"),
];

impl CommandKind {
    pub fn name(self) -> &'static str {
        NAMES.iter().find(|n| n.0 == self).map_or("", |n| n.1)
    }
}

impl Command {
    pub fn kind(&self) -> CommandKind {
        match self {
            Command::Init => CommandKind::Init,
            Command::Comm(_) => CommandKind::Comm,
            Command::Apirev => CommandKind::Apirev,
            Command::Ver(_) => CommandKind::Ver,
            Command::Beep(_) => CommandKind::Beep,
            Command::Phsr(_) => CommandKind::Phsr,
            Command::Phrq(_) => CommandKind::Phrq,
            Command::Pvwr { .. } => CommandKind::Pvwr,
            Command::Phf(_) => CommandKind::Phf,
            Command::Pinit(_) => CommandKind::Pinit,
            Command::Pena { .. } => CommandKind::Pena,
            Command::Pdis(_) => CommandKind::Pdis,
            Command::Tstart => CommandKind::Tstart,
            Command::Tstop => CommandKind::Tstop,
            Command::Bx(_) => CommandKind::Bx,
            Command::Tx(_) => CommandKind::Tx,
        }
    }

    /// The passive-tool PHRQ (`PHRQ:*********1****`, as scikit-surgerynditracker sends it).
    pub fn phrq_passive() -> Self {
        Command::Phrq(*b"*********1****")
    }

    fn push_args(&self, out: &mut Vec<u8>) -> Result<(), NdiError> {
        match self {
            Command::Init | Command::Apirev | Command::Tstart | Command::Tstop => {}
            Command::Comm(s) => out.extend_from_slice(&s.digits()),
            Command::Ver(n) | Command::Beep(n) if *n > 15 => {
                return Err(NdiError::OutOfRange("VER/BEEP argument"));
            }
            Command::Ver(n) | Command::Beep(n) => push_hex(out, u32::from(*n), 1),
            Command::Phsr(f) => push_hex(out, u32::from(f.code()), 2),
            Command::Phrq(p) if !p.iter().all(|c| c.is_ascii_graphic()) => {
                return Err(NdiError::InvalidArgument("PHRQ pattern"));
            }
            Command::Phrq(p) => out.extend_from_slice(p),
            Command::Pvwr {
                handle,
                address,
                data,
            } => {
                push_hex(out, u32::from(*handle), 2);
                push_hex(out, u32::from(*address), 4);
                data.iter().for_each(|b| push_hex(out, u32::from(*b), 2));
            }
            Command::Phf(h) | Command::Pinit(h) | Command::Pdis(h) => {
                push_hex(out, u32::from(*h), 2)
            }
            Command::Pena { handle, priority } => {
                push_hex(out, u32::from(*handle), 2);
                out.push(priority.letter());
            }
            Command::Bx(o) | Command::Tx(o) => push_hex(out, u32::from(o.0), 4),
        }
        Ok(())
    }
}

/// Appends `cmd` in `framing`, CR included, to `out`: `INIT:E3A5\r`, `TX 0801\r`.
pub fn encode_command(cmd: &Command, framing: Framing, out: &mut Vec<u8>) -> Result<(), NdiError> {
    let start = out.len();
    out.extend_from_slice(cmd.kind().name().as_bytes());
    out.push(if framing == Framing::Crc { b':' } else { b' ' });
    let args_at = out.len();
    if let Err(e) = cmd.push_args(out) {
        out.truncate(start);
        return Err(e);
    }
    match framing {
        Framing::Crc => {
            let crc = crc16(out.get(start..).unwrap_or(&[]));
            push_hex(out, u32::from(crc), 4);
        }
        Framing::Space if out.len() == args_at => {
            out.pop(); // no arguments: `INIT\r`
        }
        Framing::Space => {}
    }
    out.push(b'\r');
    Ok(())
}

/// Length of the first complete command line in `buf` (through its CR), `None` if more bytes
/// are needed, or an error when no CR came within [`MAX_COMMAND`] bytes.
pub fn command_len(buf: &[u8]) -> Result<Option<usize>, NdiError> {
    match buf.iter().take(MAX_COMMAND).position(|b| *b == b'\r') {
        Some(i) => Ok(Some(i + 1)),
        None if buf.len() >= MAX_COMMAND => Err(NdiError::Oversize(MAX_COMMAND)),
        None => Ok(None),
    }
}

/// Decodes one command line (the device's side), with or without its trailing CR. A colon
/// form's CRC is verified (a mismatch is the device's `ERROR04`, see [`NdiError::device_error`]).
pub fn decode_command(line: &[u8]) -> Result<(Command, Framing), NdiError> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.len() >= MAX_COMMAND {
        return Err(NdiError::Oversize(MAX_COMMAND));
    }
    let name_end = line
        .iter()
        .position(|c| *c == b':' || *c == b' ')
        .unwrap_or(line.len());
    let (name, rest) = line.split_at(name_end);
    let kind = NAMES
        .iter()
        .find(|n| n.1.as_bytes().eq_ignore_ascii_case(name))
        .map(|n| n.0)
        .ok_or(NdiError::UnknownCommand)?;
    let (args, framing) = match rest.split_first() {
        Some((b':', tail)) => (check_crc(line, tail)?, Framing::Crc),
        Some((_, tail)) => (tail, Framing::Space),
        None => (rest, Framing::Space),
    };
    Ok((parse_args(kind, args)?, framing))
}

/// Verifies the 4-hex CRC at the end of a colon-form line; returns the arguments before it.
fn check_crc<'a>(line: &[u8], tail: &'a [u8]) -> Result<&'a [u8], NdiError> {
    let split = tail.len().checked_sub(4).ok_or(NdiError::Truncated)?;
    let (args, crc_hex) = tail.split_at(split);
    let received = parse_hex(crc_hex)? as u16;
    let covered = line.get(..line.len() - 4).ok_or(NdiError::Truncated)?;
    let computed = crc16(covered);
    if computed != received {
        return Err(NdiError::BadCrc { computed, received });
    }
    Ok(args)
}

fn handle_arg(a: &[u8]) -> Result<u8, NdiError> {
    if a.len() != 2 {
        return Err(NdiError::InvalidArgument("port handle"));
    }
    Ok(parse_hex(a)? as u8)
}

fn parse_args(kind: CommandKind, a: &[u8]) -> Result<Command, NdiError> {
    let none = |c: Command| {
        if a.is_empty() {
            Ok(c)
        } else {
            Err(NdiError::TrailingBytes(a.len()))
        }
    };
    let digit = || match a {
        [d] => Ok(parse_hex(&[*d])? as u8),
        _ => Err(NdiError::InvalidArgument("one hex digit")),
    };
    let options = || match a.len() {
        0 => Ok(ReplyOptions(ReplyOptions::TRANSFORMS)),
        4 => Ok(ReplyOptions(parse_hex(a)? as u16)),
        _ => Err(NdiError::InvalidArgument("reply options")),
    };
    Ok(match kind {
        CommandKind::Init => none(Command::Init)?,
        CommandKind::Apirev => none(Command::Apirev)?,
        CommandKind::Tstart => none(Command::Tstart)?,
        CommandKind::Tstop => none(Command::Tstop)?,
        CommandKind::Comm => Command::Comm(CommSettings::parse(a)?),
        CommandKind::Ver => Command::Ver(digit()?),
        CommandKind::Beep => Command::Beep(digit()?),
        CommandKind::Phsr => Command::Phsr(phsr_filter(a)?),
        CommandKind::Phrq => Command::Phrq(phrq_pattern(a)?),
        CommandKind::Pvwr => pvwr(a)?,
        CommandKind::Phf => Command::Phf(handle_arg(a)?),
        CommandKind::Pinit => Command::Pinit(handle_arg(a)?),
        CommandKind::Pdis => Command::Pdis(handle_arg(a)?),
        CommandKind::Pena => pena(a)?,
        CommandKind::Bx => Command::Bx(options()?),
        CommandKind::Tx => Command::Tx(options()?),
    })
}

fn phsr_filter(a: &[u8]) -> Result<PhsrFilter, NdiError> {
    if a.is_empty() {
        return Ok(PhsrFilter::All);
    }
    let code = if a.len() == 2 {
        parse_hex(a)?
    } else {
        u32::MAX
    };
    PHSR_FILTERS
        .get(code as usize)
        .copied()
        .ok_or(NdiError::InvalidArgument("PHSR filter"))
}

fn phrq_pattern(a: &[u8]) -> Result<[u8; 14], NdiError> {
    let p = <[u8; 14]>::try_from(a).map_err(|_| NdiError::InvalidArgument("PHRQ pattern"))?;
    if !p.iter().all(|c| c.is_ascii_graphic()) {
        return Err(NdiError::InvalidArgument("PHRQ pattern"));
    }
    Ok(p)
}

fn pvwr(a: &[u8]) -> Result<Command, NdiError> {
    if a.len() != 2 + 4 + 128 {
        return Err(NdiError::InvalidArgument(
            "PVWR is hh AAAA + 128 hex digits",
        ));
    }
    let mut c = Cursor::new(a);
    let handle = c.hex(2)? as u8;
    let address = c.hex(4)? as u16;
    let mut data = [0u8; 64];
    for b in data.iter_mut() {
        *b = c.hex(2)? as u8;
    }
    Ok(Command::Pvwr {
        handle,
        address,
        data,
    })
}

fn pena(a: &[u8]) -> Result<Command, NdiError> {
    let (h, p) = match a {
        [h1, h2, p] => ([*h1, *h2], *p),
        _ => return Err(NdiError::InvalidArgument("PENA is hh + priority")),
    };
    let priority = match p.to_ascii_uppercase() {
        b'S' => Priority::Static,
        b'D' => Priority::Dynamic,
        b'B' => Priority::ButtonBox,
        _ => return Err(NdiError::InvalidArgument("priority (S, D or B)")),
    };
    Ok(Command::Pena {
        handle: handle_arg(&h)?,
        priority,
    })
}
