//! JR3 PCI receiver at register level: a `no_std`, allocation-free driver for one channel
//! (one six-axis force/torque sensor) over [`crate::Mmio`].
//!
//! Facts from the Linux comedi driver `jr3_pci` and its header (see [`regs`]): each
//! channel is a `0x80000`-byte block of BAR0 (program memory low and high halves, the
//! sensor data area, a reset register); the DSP needs its firmware downloaded at power-up
//! ([`idm`], [`Jr3::download_firmware`]); data are 16-bit words, `+-16384` = full scale.
//!
//! Units: the full-scale words are in the sensor's units (the `units` word). For JR3's
//! metric code 1 those are **N for forces and dN·m for moments** (comedi scales its force
//! ranges by 1000 and its moment ranges by 100 from the same words, i.e. kN and kN·m),
//! so `Fx = raw * fs / 16384` N and `Mx = raw * fs / 16384 / 10` N·m. Codes 0 (lbf, lbf·in)
//! and 3 (klbf, klbf·in) are converted too; code 2 and the reserved codes are refused
//! ([`Units::si_factors`]).
//!
//! Unlike comedi, saturation is not ignored: every reading carries the errors and
//! warnings words as a [`crate::SensorStatus`].

mod driver;
mod error;
#[cfg(any(feature = "fakes", doc))]
pub mod fake;
pub mod idm;
pub mod regs;

pub use driver::{Jr3, Jr3Config, SensorInfo, Units};
pub use error::Jr3Error;
pub use idm::{Firmware, IdmError};

/// The JR3 PCI vendor id.
pub const PCI_VENDOR: u16 = 0x1762;
/// JR3 PCI device ids: 0x1111 and 0x3111 have one channel, 0x3112/0x3113/0x3114 two,
/// three and four.
pub const PCI_DEVICES: [u16; 5] = [0x1111, 0x3111, 0x3112, 0x3113, 0x3114];

/// Channels (sensors) on a JR3 PCI card with this device id, `None` if it is not one.
pub fn channel_count(device: u16) -> Option<usize> {
    match device {
        0x1111 | 0x3111 => Some(1),
        0x3112 => Some(2),
        0x3113 => Some(3),
        0x3114 => Some(4),
        _ => None,
    }
}
