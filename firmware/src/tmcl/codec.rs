//! The TMCL codec: the 9-byte request and reply frames of the Trinamic
//! TMCM-6214, their checksum, and the protocol's numbers. Pure: no I/O.

/// Every TMCL request and reply is this long.
pub const FRAME_LEN: usize = 9;

/// The module address a TMCM-6214 ships with.
pub const DEFAULT_MODULE_ADDRESS: u8 = 1;

/// The reply address a TMCM-6214 ships with: the first byte of its
/// replies (its "serial host address" setting).
pub const DEFAULT_HOST_ADDRESS: u8 = 2;

/// TMCL command numbers used by the rig.
pub mod command {
    /// Motor stop.
    pub const MST: u8 = 3;
    /// Move to position (type: [`super::mvp`]).
    pub const MVP: u8 = 4;
    /// Set axis parameter.
    pub const SAP: u8 = 5;
    /// Get axis parameter.
    pub const GAP: u8 = 6;
    /// Set global parameter.
    pub const SGP: u8 = 9;
    /// Get global parameter.
    pub const GGP: u8 = 10;
}

/// Global parameter banks (the `motor` byte of SGP/GGP).
pub mod bank {
    /// The module's configuration: serial address, baud rate, telegram
    /// pause and the like, kept in EEPROM.
    pub const CONFIGURATION: u8 = 0;
    /// The user variables of TMCL programs, in RAM; whether a reset
    /// restores them from EEPROM is configuration bank global parameter 85.
    pub const USER_VARIABLES: u8 = 2;
}

/// MVP types.
pub mod mvp {
    /// Move to an absolute position (microsteps).
    pub const ABSOLUTE: u8 = 0;
    /// Move by a signed offset from the current target (microsteps).
    pub const RELATIVE: u8 = 1;
}

/// Axis parameter numbers (the `type_` of SAP/GAP).
pub mod axis {
    /// Target position, microsteps.
    pub const TARGET_POSITION: u8 = 0;
    /// Actual position, microsteps.
    pub const ACTUAL_POSITION: u8 = 1;
    /// Target velocity.
    pub const TARGET_VELOCITY: u8 = 2;
    /// Actual velocity.
    pub const ACTUAL_VELOCITY: u8 = 3;
    /// 1 once the actual position equals the target.
    pub const POSITION_REACHED: u8 = 8;
}

/// Status codes a module may send (`status` byte of a reply).
pub mod status {
    /// Success.
    pub const OK: u8 = 100;
    /// Success; command stored in EEPROM (download mode).
    pub const STORED_TO_EEPROM: u8 = 101;
    /// The module saw a wrong checksum in the request.
    pub const WRONG_CHECKSUM: u8 = 1;
    /// Unknown command number.
    pub const INVALID_COMMAND: u8 = 2;
    /// Type (parameter number) not valid for the command.
    pub const WRONG_TYPE: u8 = 3;
    /// Value out of range.
    pub const INVALID_VALUE: u8 = 4;
    /// Configuration EEPROM locked.
    pub const EEPROM_LOCKED: u8 = 5;
    /// Command not available in this module or mode.
    pub const COMMAND_NOT_AVAILABLE: u8 = 6;
}

/// 8-bit sum of `bytes`: the last byte of every frame sums its first 8.
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |sum, &b| sum.wrapping_add(b))
}

/// Appends the checksum to the first 8 bytes of a frame.
fn frame(head: [u8; FRAME_LEN - 1]) -> [u8; FRAME_LEN] {
    let [a, b, c, d, e, f, g, h] = head;
    [a, b, c, d, e, f, g, h, checksum(&head)]
}

/// What a TMCL frame can be wrong about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TmclError {
    /// Status 1: the module saw a wrong checksum in our request.
    WrongChecksum,
    /// Status 2.
    InvalidCommand,
    /// Status 3.
    WrongType,
    /// Status 4.
    InvalidValue,
    /// Status 5.
    EepromLocked,
    /// Status 6.
    CommandNotAvailable,
    /// A status code the protocol does not define (pytrinamic also knows
    /// 9, "maximum exceeded").
    UnknownStatus(u8),
    /// The frame's own checksum is wrong: corrupted or misaligned bytes.
    BadChecksum {
        /// Sum of the first 8 bytes.
        expected: u8,
        /// The 9th byte.
        received: u8,
    },
    /// The reply is addressed to another host than us.
    ReplyAddressMismatch {
        /// Our host address.
        expected: u8,
        /// The reply's first byte.
        received: u8,
    },
    /// The reply names another module than the one asked.
    AddressMismatch {
        /// The request's module address.
        expected: u8,
        /// The reply's module address.
        received: u8,
    },
    /// The reply answers another command than the one sent.
    CommandMismatch {
        /// The request's command.
        expected: u8,
        /// The reply's command.
        received: u8,
    },
}

/// One request frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    /// Module address.
    pub address: u8,
    /// Command number ([`command`]).
    pub command: u8,
    /// Type: parameter number or command mode.
    pub type_: u8,
    /// Motor or bank number.
    pub motor: u8,
    /// Value, sent big-endian two's complement.
    pub value: i32,
}

impl Request {
    /// GAP: read axis parameter `parameter` of `motor`.
    pub const fn gap(address: u8, motor: u8, parameter: u8) -> Self {
        Self {
            address,
            command: command::GAP,
            type_: parameter,
            motor,
            value: 0,
        }
    }

    /// SAP: set axis parameter `parameter` of `motor` to `value`.
    pub const fn sap(address: u8, motor: u8, parameter: u8, value: i32) -> Self {
        Self {
            address,
            command: command::SAP,
            type_: parameter,
            motor,
            value,
        }
    }

    /// MVP: move `motor` (`mode` from [`mvp`]) to/by `microsteps`.
    pub const fn mvp(address: u8, motor: u8, mode: u8, microsteps: i32) -> Self {
        Self {
            address,
            command: command::MVP,
            type_: mode,
            motor,
            value: microsteps,
        }
    }

    /// SGP: set global parameter `parameter` of `bank` ([`bank`]) to
    /// `value`.
    pub const fn sgp(address: u8, bank: u8, parameter: u8, value: i32) -> Self {
        Self {
            address,
            command: command::SGP,
            type_: parameter,
            motor: bank,
            value,
        }
    }

    /// GGP: read global parameter `parameter` of `bank` ([`bank`]).
    pub const fn ggp(address: u8, bank: u8, parameter: u8) -> Self {
        Self {
            address,
            command: command::GGP,
            type_: parameter,
            motor: bank,
            value: 0,
        }
    }

    /// MST: stop `motor`.
    pub const fn mst(address: u8, motor: u8) -> Self {
        Self {
            address,
            command: command::MST,
            type_: 0,
            motor,
            value: 0,
        }
    }

    /// The 9 bytes on the wire.
    pub fn to_bytes(&self) -> [u8; FRAME_LEN] {
        let [v0, v1, v2, v3] = self.value.to_be_bytes();
        frame([
            self.address,
            self.command,
            self.type_,
            self.motor,
            v0,
            v1,
            v2,
            v3,
        ])
    }

    /// Decodes a request, e.g. in a simulated module; checks the checksum.
    pub fn from_bytes(bytes: &[u8; FRAME_LEN]) -> Result<Self, TmclError> {
        let [address, command, type_, motor, v0, v1, v2, v3, _] = *bytes;
        verify_checksum(bytes)?;
        Ok(Self {
            address,
            command,
            type_,
            motor,
            value: i32::from_be_bytes([v0, v1, v2, v3]),
        })
    }
}

/// Checks a frame's 9th byte against the sum of its first 8.
fn verify_checksum(bytes: &[u8; FRAME_LEN]) -> Result<(), TmclError> {
    let [a, b, c, d, e, f, g, h, received] = *bytes;
    let expected = checksum(&[a, b, c, d, e, f, g, h]);
    if expected == received {
        Ok(())
    } else {
        Err(TmclError::BadChecksum { expected, received })
    }
}

/// The two success codes; anything else is a [`TmclError`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyStatus {
    /// 100.
    Ok,
    /// 101.
    StoredToEeprom,
}

impl ReplyStatus {
    fn from_code(code: u8) -> Result<Self, TmclError> {
        match code {
            status::OK => Ok(Self::Ok),
            status::STORED_TO_EEPROM => Ok(Self::StoredToEeprom),
            status::WRONG_CHECKSUM => Err(TmclError::WrongChecksum),
            status::INVALID_COMMAND => Err(TmclError::InvalidCommand),
            status::WRONG_TYPE => Err(TmclError::WrongType),
            status::INVALID_VALUE => Err(TmclError::InvalidValue),
            status::EEPROM_LOCKED => Err(TmclError::EepromLocked),
            status::COMMAND_NOT_AVAILABLE => Err(TmclError::CommandNotAvailable),
            other => Err(TmclError::UnknownStatus(other)),
        }
    }

    const fn code(self) -> u8 {
        match self {
            Self::Ok => status::OK,
            Self::StoredToEeprom => status::STORED_TO_EEPROM,
        }
    }
}

/// One successful reply frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reply {
    /// The host address the module replies to (a module setting,
    /// [`DEFAULT_HOST_ADDRESS`] unless changed).
    pub reply_address: u8,
    /// The replying module.
    pub module_address: u8,
    /// Which success.
    pub status: ReplyStatus,
    /// The command answered.
    pub command: u8,
    /// Value, e.g. the parameter GAP asked for.
    pub value: i32,
}

impl Reply {
    /// Decodes a reply on its own: checksum, then status.
    pub fn parse(bytes: &[u8; FRAME_LEN]) -> Result<Self, TmclError> {
        let [
            reply_address,
            module_address,
            code,
            command,
            v0,
            v1,
            v2,
            v3,
            _,
        ] = *bytes;
        verify_checksum(bytes)?;
        Ok(Self {
            reply_address,
            module_address,
            status: ReplyStatus::from_code(code)?,
            command,
            value: i32::from_be_bytes([v0, v1, v2, v3]),
        })
    }

    /// Decodes the reply to `request` for host `host_address`: checksum,
    /// then that it is addressed to us, comes from the module asked and
    /// answers the command sent (another module's traffic on a shared bus,
    /// or a stale reply to an earlier request, must not pass as this one's),
    /// then status.
    pub fn parse_for(
        request: &Request,
        host_address: u8,
        bytes: &[u8; FRAME_LEN],
    ) -> Result<Self, TmclError> {
        let [reply_address, module_address, _, command, _, _, _, _, _] = *bytes;
        verify_checksum(bytes)?;
        if reply_address != host_address {
            return Err(TmclError::ReplyAddressMismatch {
                expected: host_address,
                received: reply_address,
            });
        }
        if module_address != request.address {
            return Err(TmclError::AddressMismatch {
                expected: request.address,
                received: module_address,
            });
        }
        if command != request.command {
            return Err(TmclError::CommandMismatch {
                expected: request.command,
                received: command,
            });
        }
        Self::parse(bytes)
    }

    /// The 9 bytes on the wire, e.g. for a simulated module.
    pub fn to_bytes(&self) -> [u8; FRAME_LEN] {
        let [v0, v1, v2, v3] = self.value.to_be_bytes();
        frame([
            self.reply_address,
            self.module_address,
            self.status.code(),
            self.command,
            v0,
            v1,
            v2,
            v3,
        ])
    }
}
