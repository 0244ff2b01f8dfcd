//! One card, two capabilities: [`Q8Encoders`] and [`Q8Drives`] share a `RefCell<Q8<M>>`
//! (no allocation) and borrow it only inside a method, so the control cycle can hold both
//! mutably at once.

use super::card::{Q8, Q8Channel};
use super::error::Q8Error;
use super::regs;
use crate::drive::{JointMask, MotorDrives, StopInput};
use crate::encoder::{EncoderScale, Encoders};
use crate::error::ErrorType;
use crate::mmio::Mmio;
use core::cell::RefCell;

/// Every channel on the card, and no channel (encoder or DAC, as `pick` chooses) twice.
fn check_channels<const N: usize>(
    channels: &[Q8Channel; N],
    pick: impl Fn(&Q8Channel) -> usize,
) -> Result<(), Q8Error> {
    let mut seen = 0u32;
    for ch in channels {
        if ch.encoder >= regs::CHANNELS || ch.dac >= regs::CHANNELS {
            return Err(Q8Error::InvalidChannel { channel: ch.encoder.max(ch.dac) });
        }
        let bit = 1 << pick(ch);
        if seen & bit != 0 {
            return Err(Q8Error::InvalidChannel { channel: pick(ch) });
        }
        seen |= bit;
    }
    Ok(())
}

/// The joint encoders of a shared Q8: joint `i` on encoder `channels[i].encoder`, its stuck
/// check against DAC `channels[i].dac`.
#[derive(Debug)]
pub struct Q8Encoders<'a, M: Mmio, const N: usize> {
    card: &'a RefCell<Q8<M>>,
    channels: [Q8Channel; N],
    scales: [EncoderScale; N],
}

impl<'a, M: Mmio, const N: usize> Q8Encoders<'a, M, N> {
    /// Encoders on `channels`, every joint an FHA-8C-100 ([`EncoderScale::FHA8C_100`]).
    ///
    /// # Errors
    /// [`Q8Error::InvalidChannel`] for a channel not on the card, an encoder used twice or
    /// not initialised ([`super::Q8Config::encoder_channels`]); [`Q8Error::Busy`] if the card
    /// is borrowed.
    pub fn new(card: &'a RefCell<Q8<M>>, channels: [Q8Channel; N]) -> Result<Self, Q8Error> {
        check_channels(&channels, |ch| ch.encoder)?;
        let mask = card.try_borrow().map_err(|_| Q8Error::Busy)?.config().encoder_channels;
        if let Some(ch) = channels.iter().find(|ch| mask & (1 << ch.encoder) == 0) {
            return Err(Q8Error::InvalidChannel { channel: ch.encoder });
        }
        Ok(Self { card, channels, scales: [EncoderScale::FHA8C_100; N] })
    }

    /// The same encoders with per-joint scales.
    #[must_use]
    pub fn with_scales(self, scales: [EncoderScale; N]) -> Self {
        Self { scales, ..self }
    }

    /// The channel of each joint.
    pub fn channels(&self) -> &[Q8Channel; N] {
        &self.channels
    }

    /// Accept the next reading of every joint whatever its jump (after a glitch that was
    /// real motion).
    ///
    /// # Errors
    /// [`Q8Error::Busy`] if the card is borrowed.
    pub fn resync(&mut self) -> Result<(), Q8Error> {
        let mut card = self.card.try_borrow_mut().map_err(|_| Q8Error::Busy)?;
        for ch in &self.channels {
            card.resync(ch.encoder)?;
        }
        Ok(())
    }
}

impl<M: Mmio, const N: usize> ErrorType for Q8Encoders<'_, M, N> {
    type Error = Q8Error;
}

impl<M: Mmio, const N: usize> Encoders<N> for Q8Encoders<'_, M, N> {
    fn read_counts(&mut self) -> Result<[i64; N], Q8Error> {
        self.card.try_borrow_mut().map_err(|_| Q8Error::Busy)?.read_counts(&self.channels)
    }

    fn scales(&self) -> &[EncoderScale; N] {
        &self.scales
    }
}

/// The motor drives of a shared Q8: joint `i` on DAC `channels[i].dac`. Dropping it sets
/// every output to 0 V.
#[derive(Debug)]
pub struct Q8Drives<'a, M: Mmio, const N: usize> {
    card: &'a RefCell<Q8<M>>,
    channels: [Q8Channel; N],
}

impl<'a, M: Mmio, const N: usize> Q8Drives<'a, M, N> {
    /// Drives on `channels`.
    ///
    /// # Errors
    /// [`Q8Error::InvalidChannel`] for a channel not on the card or a DAC used twice.
    pub fn new(card: &'a RefCell<Q8<M>>, channels: [Q8Channel; N]) -> Result<Self, Q8Error> {
        check_channels(&channels, |ch| ch.dac)?;
        Ok(Self { card, channels })
    }

    /// The channel of each joint.
    pub fn channels(&self) -> &[Q8Channel; N] {
        &self.channels
    }
}

impl<M: Mmio, const N: usize> ErrorType for Q8Drives<'_, M, N> {
    type Error = Q8Error;
}

impl<M: Mmio, const N: usize> MotorDrives<N> for Q8Drives<'_, M, N> {
    fn enable(&mut self) -> Result<(), Q8Error> {
        self.card.try_borrow_mut().map_err(|_| Q8Error::Busy)?.enable()
    }

    fn disable(&mut self) -> Result<(), Q8Error> {
        self.card.try_borrow_mut().map_err(|_| Q8Error::Busy)?.disable()
    }

    fn safe_stop(&mut self) {
        // NOTE: the borrow fails only if another handle's method is on the stack (re-entry);
        // the card's own Drop still sets 0 V.
        if let Ok(mut card) = self.card.try_borrow_mut() {
            card.safe_stop();
        }
    }

    fn is_enabled(&self) -> bool {
        self.card.try_borrow().is_ok_and(|card| card.is_enabled())
    }

    fn brakes_engaged(&self) -> bool {
        // NOTE: a card borrowed elsewhere cannot be asked; the brakes are fail-safe, and
        // "engaged" is the answer that never lets a caller assume a free joint.
        self.card.try_borrow().map_or(true, |card| card.brakes_engaged())
    }

    fn stop_input(&mut self) -> Result<StopInput, Q8Error> {
        self.card.try_borrow_mut().map_err(|_| Q8Error::Busy)?.stop_input()
    }

    fn command_volts(&mut self, volts: &[f64; N]) -> Result<JointMask, Q8Error> {
        self.card.try_borrow_mut().map_err(|_| Q8Error::Busy)?.command_volts(&self.channels, volts)
    }
}

impl<M: Mmio, const N: usize> Drop for Q8Drives<'_, M, N> {
    fn drop(&mut self) {
        self.safe_stop();
    }
}

/// Both handles on one channel map: joint `i` on encoder `channels[i].encoder` and DAC
/// `channels[i].dac`, default scales.
///
/// # Errors
/// As [`Q8Encoders::new`] and [`Q8Drives::new`].
pub fn split<'a, M: Mmio, const N: usize>(
    card: &'a RefCell<Q8<M>>,
    channels: [Q8Channel; N],
) -> Result<(Q8Encoders<'a, M, N>, Q8Drives<'a, M, N>), Q8Error> {
    let drives = Q8Drives::new(card, channels)?;
    let encoders = Q8Encoders::new(card, channels)?;
    Ok((encoders, drives))
}
