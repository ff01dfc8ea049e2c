//! The Combined API session (reset, `INIT`, `COMM`, tool ports, `TSTART`, tracking) as a state
//! machine, shared by the host driver (to sequence) and the device simulator (to answer an
//! out-of-order command with the device's error):
//!
//! ```text
//! (break) -> RESET          Reset   : INIT, COMM, VER, APIREV; others ERROR10
//! INIT    -> OKAY           Setup   : COMM (switch baud after OKAY), PHSR, PHRQ -> handle,
//!                                     PVWR (ROM, 64 bytes a time), PHF, PINIT, PENA, PDIS, TSTART
//! TSTART  -> OKAY           Tracking: BX, TX, PHSR, TSTOP (-> Setup); others ERROR0C
//! ```
//!
//! Use: `check` before sending (host) or on receipt (device); then `apply` with the reply.

use super::command::{CommSettings, Command, CommandKind, PhsrFilter, Priority};
use super::reply::{ErrorCode, HandleInfo, Reply};

/// The device's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// After power-up or a serial break: 9600 8N1, not initialized.
    Reset,
    /// After INIT: tool setup.
    Setup,
    /// After TSTART.
    Tracking,
}

/// What the session knows of one port handle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct HandleState {
    pub handle: u8,
    pub rom_written: bool,
    pub initialized: bool,
    pub enabled: Option<Priority>,
}

/// What a successful command changed that the transport must act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    None,
    /// COMM was accepted: switch the serial line now, after the OKAY.
    SwitchComm(CommSettings),
    /// PHRQ allocated this handle.
    Allocated(u8),
    /// The device reset (RESET reply): back to 9600 baud.
    Reset,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Session {
    mode: Mode,
    comm: CommSettings,
    handles: Vec<HandleState>,
}

impl Default for Session {
    fn default() -> Self {
        Self::new()
    }
}

const ALWAYS: [CommandKind; 2] = [CommandKind::Ver, CommandKind::Apirev];
const IN_RESET: [CommandKind; 2] = [CommandKind::Init, CommandKind::Comm];
const IN_SETUP: [CommandKind; 10] = [
    CommandKind::Init,
    CommandKind::Comm,
    CommandKind::Beep,
    CommandKind::Phsr,
    CommandKind::Phrq,
    CommandKind::Pvwr,
    CommandKind::Phf,
    CommandKind::Pinit,
    CommandKind::Pena,
    CommandKind::Pdis,
];
const IN_TRACKING: [CommandKind; 5] = [
    CommandKind::Beep,
    CommandKind::Phsr,
    CommandKind::Bx,
    CommandKind::Tx,
    CommandKind::Tstop,
];

impl Session {
    pub fn new() -> Self {
        Self {
            mode: Mode::Reset,
            comm: CommSettings::DEFAULT,
            handles: Vec::new(),
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The serial settings in force.
    pub fn comm(&self) -> CommSettings {
        self.comm
    }

    pub fn handle(&self, handle: u8) -> Option<HandleState> {
        self.handles.iter().find(|h| h.handle == handle).copied()
    }

    pub fn handles(&self) -> &[HandleState] {
        &self.handles
    }

    /// Serial break or power cycle.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Device side: a wired tool was plugged in and got `handle` (not yet initialized).
    pub fn plug(&mut self, handle: u8) {
        if self.handle(handle).is_none() {
            self.handles.push(HandleState {
                handle,
                rom_written: false,
                initialized: false,
                enabled: None,
            });
        }
    }

    /// Device side: the handle PHRQ would allocate next (lowest free from 0x01).
    pub fn next_free_handle(&self) -> Option<u8> {
        (0x01..=0xFFu8).find(|h| self.handle(*h).is_none())
    }

    /// The command kinds the device accepts now (argument checks aside).
    pub fn allowed(&self) -> Vec<CommandKind> {
        let mode: &[CommandKind] = match self.mode {
            Mode::Reset => &IN_RESET,
            Mode::Setup => &IN_SETUP,
            Mode::Tracking => &IN_TRACKING,
        };
        let mut v: Vec<_> = ALWAYS.iter().chain(mode).copied().collect();
        if self.mode == Mode::Setup {
            v.push(CommandKind::Tstart);
        }
        v
    }

    /// Would the device accept `cmd` now? `Err` is the device's error reply.
    pub fn check(&self, cmd: &Command) -> Result<(), ErrorCode> {
        if !self.allowed().contains(&cmd.kind()) {
            return Err(match self.mode {
                Mode::Reset => ErrorCode::SYSTEM_NOT_INITIALIZED,
                _ => ErrorCode::INVALID_MODE,
            });
        }
        let known = |h: &u8| self.handle(*h).ok_or(ErrorCode::INVALID_HANDLE);
        match cmd {
            Command::Pvwr { handle, .. } | Command::Phf(handle) | Command::Pinit(handle) => {
                known(handle).map(|_| ())
            }
            Command::Pena { handle, .. } => match known(handle)? {
                s if s.initialized => Ok(()),
                _ => Err(ErrorCode::NOT_INITIALIZED_HANDLE),
            },
            Command::Pdis(handle) => match known(handle)? {
                s if s.enabled.is_some() => Ok(()),
                _ => Err(ErrorCode::NOT_ENABLED_HANDLE),
            },
            _ => Ok(()),
        }
    }

    /// Updates the session after `reply` to `cmd`. Error replies change nothing.
    pub fn apply(&mut self, cmd: &Command, reply: &Reply) -> Transition {
        match reply {
            Reply::Reset => {
                self.reset();
                return Transition::Reset;
            }
            Reply::Error(_) => return Transition::None,
            _ => {}
        }
        match (cmd, reply) {
            (Command::Init, _) => self.mode = Mode::Setup,
            (Command::Comm(s), _) => {
                self.comm = *s;
                return Transition::SwitchComm(*s);
            }
            (Command::Phrq(_), Reply::Handle(h)) => {
                self.plug(*h);
                return Transition::Allocated(*h);
            }
            (Command::Pvwr { handle, .. }, _) => self.update(*handle, |s| s.rom_written = true),
            (Command::Phf(handle), _) => self.handles.retain(|s| s.handle != *handle),
            (Command::Pinit(handle), _) => self.update(*handle, |s| s.initialized = true),
            (Command::Pena { handle, priority }, _) => {
                self.update(*handle, |s| s.enabled = Some(*priority))
            }
            (Command::Pdis(handle), _) => self.update(*handle, |s| s.enabled = None),
            (Command::Tstart, _) => self.mode = Mode::Tracking,
            (Command::Tstop, _) => self.mode = Mode::Setup,
            _ => {}
        }
        Transition::None
    }

    fn update(&mut self, handle: u8, f: impl FnOnce(&mut HandleState)) {
        if let Some(s) = self.handles.iter_mut().find(|s| s.handle == handle) {
            f(s);
        }
    }

    /// Device side: the PHSR reply for `filter` from the handle table. Status bits as the port
    /// status: 0x001 occupied, 0x010 initialized, 0x020 enabled.
    pub fn phsr(&self, filter: PhsrFilter) -> Vec<HandleInfo> {
        let keep = |s: &HandleState| match filter {
            PhsrFilter::All => true,
            PhsrFilter::ToFree => false,
            PhsrFilter::ToInitialize => !s.initialized,
            PhsrFilter::ToEnable => s.initialized && s.enabled.is_none(),
            PhsrFilter::Enabled => s.enabled.is_some(),
        };
        let status = |s: &HandleState| {
            0x001
                | if s.initialized { 0x010 } else { 0 }
                | if s.enabled.is_some() { 0x020 } else { 0 }
        };
        self.handles
            .iter()
            .filter(|s| keep(s))
            .map(|s| HandleInfo {
                handle: s.handle,
                status: status(s),
            })
            .collect()
    }
}
