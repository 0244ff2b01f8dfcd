//! The JR3 channel driver over [`Mmio`].

use super::error::Jr3Error;
use super::idm::Firmware;
use super::regs::{self, word_offset};
use crate::error::ErrorType;
use crate::ft::{
    AxisMask, FilterStage, ForceTorqueSensor, SensorStatus, StaleWatch, StatusFlags, WrenchSample,
};
use crate::mmio::Mmio;

/// Error-word bits of the six axes (saturation; the same bits in the warnings word mean
/// near saturation).
const AXIS_BITS: u16 = 0x003f;

/// The engineering units of a sensor's full scales (the `units` word; set at manufacture).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Units {
    /// 0: pounds, inch-pounds (lengths in mils).
    PoundInch,
    /// 1: newtons, decinewton-metres (lengths in 0.1 mm): JR3's metric units.
    NewtonDecinewtonMetre,
    /// 2: kilograms-force, kilogram-force-centimetres.
    KilogramForceCentimetre,
    /// 3: kilopounds, kiloinch-pounds.
    KilopoundKiloinch,
    /// 4 and up: reserved.
    Reserved(u16),
}

/// One pound-force in newtons (0.45359237 kg x 9.80665 m/s^2, exact).
const LBF_N: f64 = 4.448_221_615_260_5;
/// One inch in metres (exact).
const INCH_M: f64 = 0.0254;

impl Units {
    /// Decode the `units` word.
    pub fn from_word(word: u16) -> Self {
        match word {
            0 => Self::PoundInch,
            1 => Self::NewtonDecinewtonMetre,
            2 => Self::KilogramForceCentimetre,
            3 => Self::KilopoundKiloinch,
            other => Self::Reserved(other),
        }
    }

    /// The `units` word of these units.
    pub fn word(self) -> u16 {
        match self {
            Self::PoundInch => 0,
            Self::NewtonDecinewtonMetre => 1,
            Self::KilogramForceCentimetre => 2,
            Self::KilopoundKiloinch => 3,
            Self::Reserved(w) => w,
        }
    }

    /// `[N per force unit, N·m per moment unit]`, or `None` for units this driver does not
    /// convert.
    ///
    /// NOTE: code 2 is `None` on purpose: public JR3 headers disagree whether its force unit
    /// is kgf or 10 kgf, and a silent factor of ten is worse than refusing.
    pub fn si_factors(self) -> Option<[f64; 2]> {
        match self {
            Self::PoundInch => Some([LBF_N, LBF_N * INCH_M]),
            // As comedi: force full scales in N, moment full scales in dN·m.
            Self::NewtonDecinewtonMetre => Some([1.0, 0.1]),
            Self::KilopoundKiloinch => Some([1000.0 * LBF_N, 1000.0 * LBF_N * INCH_M]),
            Self::KilogramForceCentimetre | Self::Reserved(_) => None,
        }
    }
}

/// Bounds and choices of a [`Jr3`] channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Jr3Config {
    /// Reads of `command_word0` before a command is declared timed out. One read is one
    /// PCI transaction (around a microsecond), so the default 100 000 bounds a command to
    /// roughly 0.1 s on the card; comedi allows 20-100 ms.
    pub max_polls: u32,
    /// Polls of the DSP's idle counter after a firmware download before
    /// [`Jr3Error::StartupTimeout`] (each poll is preceded by the caller's pause).
    pub startup_polls: u32,
    /// Consecutive reads that may find count1 unchanged; one more is [`Jr3Error::Stale`].
    pub stale_reads: u16,
    /// The filter stage reported at start.
    pub filter: FilterStage,
}

impl Default for Jr3Config {
    fn default() -> Self {
        Self { max_polls: 100_000, startup_polls: 100_000, stale_reads: 4, filter: FilterStage::default() }
    }
}

/// What [`Jr3::attach`] found on the channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SensorInfo {
    /// Sensor serial number.
    pub serial: u16,
    /// Sensor model number.
    pub model: u16,
    /// Units of the full scales.
    pub units: Units,
    /// Full scales in use, fx..mz, in `units`.
    pub full_scales: [i16; 6],
    /// DSP software version (302 is 3.02).
    pub software_version: u16,
}

/// One channel of a JR3 PCI receiver: a six-axis force/torque sensor behind a DSP.
///
/// `M` is the channel's `0x80000`-byte block ([`regs`]). The life cycle:
/// [`Jr3::download_firmware`] after power-up (the DSP has no program before), then
/// [`Jr3::start`] once the sensor is plugged in (or [`Jr3::attach`] to take the card as
/// it is configured), then [`ForceTorqueSensor::read_wrench`] every cycle.
///
/// Staleness is judged on **count1**, whatever the filter: count1 advances with every
/// sensor sample (about 8 kHz), so it must move between any two reads of a 500 Hz cycle,
/// while the slow filters' own counters legitimately stand still for many cycles (count6
/// runs at about 8 Hz). The sample's `counter` is the selected filter's counter; for F0,
/// which has no counter word, it is count1, because F0 (the decoupled data) is recomputed
/// on every sensor sample exactly like F1, which is when count1 increments.
#[derive(Debug)]
pub struct Jr3<M> {
    mmio: M,
    config: Jr3Config,
    filter: FilterStage,
    /// `[N per force unit, N·m per moment unit]` of the attached sensor.
    factors: Option<[f64; 2]>,
    /// SI per data count, per axis; `None` until attached.
    si_per_count: Option<[f64; 6]>,
    /// Reads that found count1 unchanged.
    stale: StaleWatch,
}

impl<M: Mmio> Jr3<M> {
    /// A driver for the channel at `mmio`; no access until a method is called.
    pub fn new(mmio: M, config: Jr3Config) -> Self {
        Self {
            mmio,
            config,
            filter: config.filter,
            factors: None,
            si_per_count: None,
            stale: StaleWatch::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Jr3Config {
        &self.config
    }

    /// The register block.
    pub fn mmio(&self) -> &M {
        &self.mmio
    }

    /// The register block, mutably (tests drive a fake through it).
    pub fn mmio_mut(&mut self) -> &mut M {
        &mut self.mmio
    }

    /// Give the register block back.
    pub fn into_inner(self) -> M {
        self.mmio
    }

    /// True once [`Jr3::start`] or [`Jr3::attach`] succeeded (and no download since).
    pub fn is_started(&self) -> bool {
        self.si_per_count.is_some()
    }

    /// SI per data count `[Fx, Fy, Fz (N), Mx, My, Mz (N·m)]`: `full_scale * unit / 16384`.
    pub fn si_per_count(&self) -> Option<[f64; 6]> {
        self.si_per_count
    }

    fn word(&mut self, word: u16) -> u16 {
        // DSP words are 16 bits on 32-bit strides: the high half means nothing.
        (self.mmio.read_u32(word_offset(word)) & 0xffff) as u16
    }

    fn write_word(&mut self, word: u16, value: u16) {
        self.mmio.write_u32(word_offset(word), u32::from(value));
    }

    fn six(&mut self, first: u16) -> [i16; 6] {
        let mut out = [0i16; 6];
        for (i, v) in (0u16..).zip(out.iter_mut()) {
            *v = self.word(first + i) as i16;
        }
        out
    }

    fn write_six(&mut self, first: u16, values: [i16; 6]) {
        for (i, v) in (0u16..).zip(values) {
            self.write_word(first + i, v as u16);
        }
    }

    /// All ones in the error and warning words: bits 0x0040-0x0200 of the errors word are
    /// undefined and never set by a live DSP, so this is a missing card or a failed read.
    fn reads_all_ones(&mut self) -> bool {
        self.word(regs::ERRORS) == 0xffff && self.word(regs::WARNINGS) == 0xffff
    }

    fn check_connected(&mut self) -> Result<(), Jr3Error> {
        if self.reads_all_ones() { Err(Jr3Error::Disconnected) } else { Ok(()) }
    }

    /// Sensor present and healthy: the check comedi makes before configuring a channel
    /// (no watchdog, non-zero model and serial), plus memory and checksum faults.
    fn check_sensor(&mut self) -> Result<u16, Jr3Error> {
        self.check_connected()?;
        let errors = self.word(regs::ERRORS);
        let model = self.word(regs::MODEL_NO);
        let serial = self.word(regs::SERIAL_NO);
        let flags = StatusFlags(errors);
        if flags.contains(StatusFlags::WATCHDOG)
            || flags.contains(StatusFlags::WATCHDOG2)
            || model == 0
            || serial == 0
        {
            return Err(Jr3Error::SensorNotReady { errors, model, serial });
        }
        if flags.contains(StatusFlags::MEMORY_ERROR) || flags.contains(StatusFlags::CAL_CRC_BAD) {
            return Err(Jr3Error::DeviceFault { errors });
        }
        Ok(errors)
    }

    fn forget_sensor(&mut self) {
        self.factors = None;
        self.si_per_count = None;
        self.stale = StaleWatch::new();
    }

    /// Reset the DSP (write 0 to the reset register, as comedi does before a download).
    /// The channel must be downloaded and started again.
    pub fn reset_dsp(&mut self) {
        self.forget_sensor();
        self.mmio.write_u32(regs::RESET, 0);
    }

    /// [`Jr3::download_firmware_with`] without pauses (for fakes and already-slow buses).
    ///
    /// # Errors
    /// As [`Jr3::download_firmware_with`].
    pub fn download_firmware(&mut self, firmware: &Firmware<'_>) -> Result<usize, Jr3Error> {
        self.download_firmware_with(firmware, || {})
    }

    /// Download firmware and wait for the DSP to run it; returns the instructions written.
    ///
    /// The sequence of comedi's `jr3_pci`: reset the DSP (write 0 to the reset register),
    /// then write each 24-bit instruction, low half to `program_lo[address]` then high half
    /// to `program_hi[address]`. Comedi writes nothing after the program: the DSP runs it
    /// once loaded, and comedi waits 25 ms before reading the copyright it prints. Here the
    /// wait is bounded instead: up to [`Jr3Config::startup_polls`] reads of the DSP's idle
    /// counter (`count_x`), which a running DSP increments whenever it has nothing to do.
    ///
    /// `pause` runs after every write and before every start-up poll. Comedi waits 1 us
    /// after each write; on a real card pass a pause of at least that (see
    /// `kraken_hal::pci::pause_us`).
    ///
    /// # Errors
    /// [`Jr3Error::StartupTimeout`] if the idle counter never moved,
    /// [`Jr3Error::Disconnected`] if the card reads all ones.
    pub fn download_firmware_with(
        &mut self,
        firmware: &Firmware<'_>,
        mut pause: impl FnMut(),
    ) -> Result<usize, Jr3Error> {
        self.reset_dsp();
        let mut written = 0usize;
        for w in firmware.program_words() {
            self.mmio.write_u32(regs::program_lo_offset(w.address), u32::from(w.lo));
            pause();
            self.mmio.write_u32(regs::program_hi_offset(w.address), u32::from(w.hi));
            pause();
            written += 1;
        }
        let first = self.word(regs::COUNT_X);
        for _ in 0..self.config.startup_polls {
            pause();
            if self.word(regs::COUNT_X) != first {
                return Ok(written);
            }
        }
        if self.reads_all_ones() {
            Err(Jr3Error::Disconnected)
        } else {
            Err(Jr3Error::StartupTimeout { polls: self.config.startup_polls })
        }
    }

    /// Configure the channel as comedi does, then [`Jr3::attach`]: use an identity
    /// transform (transform 0 with an end link first), set the full scales to the DSP's
    /// recommended maxima (the largest with no loss of resolution; skipped if any reads
    /// non-positive), and use offset set 0.
    ///
    /// Unlike comedi this does not zero the offsets: the DSP sets them a few seconds after
    /// it receives the calibration, so that the output reads zero; call
    /// [`ForceTorqueSensor::tare`] or [`Jr3::set_offsets`] to choose. Comedi also waits
    /// about 10 s after the sensor appears for the offsets to settle; that wait is the
    /// caller's (this call does not block beyond its command polls).
    ///
    /// # Errors
    /// [`Jr3Error::SensorNotReady`] (no sensor yet: retry later), [`Jr3Error::DeviceFault`],
    /// [`Jr3Error::Disconnected`], a command's error, or [`Jr3::attach`]'s.
    pub fn start(&mut self) -> Result<SensorInfo, Jr3Error> {
        self.check_sensor()?;
        self.write_word(regs::TRANSFORMS, regs::LINK_END);
        self.write_word(regs::TRANSFORMS + 1, 0);
        self.use_transform(0)?;
        let max = self.max_full_scales()?;
        if max.iter().all(|&v| v > 0) {
            self.write_six(regs::FULL_SCALE, max);
            self.command(regs::CMD_SET_FULL_SCALES)?;
        }
        self.use_offset(0)?;
        self.attach()
    }

    /// Take the channel as it is configured: check the sensor, read its units and full
    /// scales, and compute the scaling. Issues no command.
    ///
    /// # Errors
    /// [`Jr3Error::SensorNotReady`], [`Jr3Error::DeviceFault`], [`Jr3Error::Disconnected`],
    /// [`Jr3Error::UnsupportedUnits`], or [`Jr3Error::OutOfRange`] for a non-positive full
    /// scale word.
    pub fn attach(&mut self) -> Result<SensorInfo, Jr3Error> {
        self.forget_sensor();
        self.check_sensor()?;
        let units = Units::from_word(self.word(regs::UNITS));
        let factors = units.si_factors().ok_or(Jr3Error::UnsupportedUnits { units: units.word() })?;
        let full_scales = self.six(regs::FULL_SCALE);
        let scale = Self::scale_of(full_scales, factors)?;
        let info = SensorInfo {
            serial: self.word(regs::SERIAL_NO),
            model: self.word(regs::MODEL_NO),
            units,
            full_scales,
            software_version: self.word(regs::SOFTWARE_VER_NO),
        };
        self.factors = Some(factors);
        self.si_per_count = Some(scale);
        Ok(info)
    }

    fn scale_of(full_scales: [i16; 6], factors: [f64; 2]) -> Result<[f64; 6], Jr3Error> {
        let mut scale = [0.0; 6];
        for (i, (s, &fs)) in scale.iter_mut().zip(full_scales.iter()).enumerate() {
            if fs <= 0 {
                return Err(Jr3Error::OutOfRange { what: "full scale word not positive" });
            }
            let unit = if i < 3 { factors[0] } else { factors[1] };
            *s = f64::from(fs) * unit / f64::from(regs::FULL_SCALE_COUNTS);
        }
        Ok(scale)
    }

    /// Issue a command with no parameters; see [`Jr3::command_with`].
    ///
    /// # Errors
    /// As [`Jr3::command_with`].
    pub fn command(&mut self, command: u16) -> Result<(), Jr3Error> {
        self.command_with(command, None)
    }

    /// Issue a command: write the parameters (`command_word2`, then `command_word1`) if any,
    /// then the command to `command_word0`, and poll `command_word0` until the DSP writes 0
    /// (done) or a negative code (error), at most [`Jr3Config::max_polls`] reads.
    ///
    /// # Errors
    /// [`Jr3Error::Busy`] if `command_word0` still holds a command (positive) before the
    /// write, [`Jr3Error::CommandFailed`], [`Jr3Error::Timeout`], [`Jr3Error::Disconnected`].
    pub fn command_with(&mut self, command: u16, params: Option<(u16, u16)>) -> Result<(), Jr3Error> {
        self.check_connected()?;
        // A negative word is the answer to an earlier failed command, not a pending one.
        let pending = self.word(regs::COMMAND_WORD0);
        if (pending as i16) > 0 {
            return Err(Jr3Error::Busy { pending });
        }
        if let Some((word1, word2)) = params {
            self.write_word(regs::COMMAND_WORD2, word2);
            self.write_word(regs::COMMAND_WORD1, word1);
        }
        self.write_word(regs::COMMAND_WORD0, command);
        for _ in 0..self.config.max_polls {
            let answer = self.word(regs::COMMAND_WORD0) as i16;
            if answer == 0 {
                return Ok(());
            }
            if answer < 0 {
                return Err(if self.reads_all_ones() {
                    Jr3Error::Disconnected
                } else {
                    Jr3Error::CommandFailed { command, code: answer }
                });
            }
        }
        Err(Jr3Error::Timeout { command, polls: self.config.max_polls })
    }

    /// Use transform `n` (0..=15), command 0x05nn.
    ///
    /// # Errors
    /// [`Jr3Error::OutOfRange`] for `n > 15`, or the command's error.
    pub fn use_transform(&mut self, n: u8) -> Result<(), Jr3Error> {
        if n > 15 {
            return Err(Jr3Error::OutOfRange { what: "transform number above 15" });
        }
        self.command(regs::CMD_USE_TRANSFORM + u16::from(n))
    }

    /// Use offset set `n` (0..=15), command 0x06nn.
    ///
    /// # Errors
    /// [`Jr3Error::OutOfRange`] for `n > 15`, or the command's error.
    pub fn use_offset(&mut self, n: u8) -> Result<(), Jr3Error> {
        if n > 15 {
            return Err(Jr3Error::OutOfRange { what: "offset number above 15" });
        }
        self.command(regs::CMD_USE_OFFSET + u16::from(n))
    }

    /// The offsets in use, fx..mz, in data counts.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn offsets(&mut self) -> Result<[i16; 6], Jr3Error> {
        self.check_connected()?;
        Ok(self.six(regs::OFFSETS))
    }

    /// Write the offsets (data counts) and issue set offsets (0x0700).
    ///
    /// # Errors
    /// The command's error.
    pub fn set_offsets(&mut self, offsets: [i16; 6]) -> Result<(), Jr3Error> {
        self.check_connected()?;
        self.write_six(regs::OFFSETS, offsets);
        self.command(regs::CMD_SET_OFFSETS)
    }

    /// The full scales in use, fx..mz, in the sensor's [`Units`].
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn full_scales(&mut self) -> Result<[i16; 6], Jr3Error> {
        self.check_connected()?;
        Ok(self.six(regs::FULL_SCALE))
    }

    /// The full scales in use in SI, `[N, N, N, N·m, N·m, N·m]`.
    ///
    /// # Errors
    /// [`Jr3Error::NotStarted`].
    pub fn full_scales_si(&self) -> Result<[f64; 6], Jr3Error> {
        let scale = self.si_per_count.ok_or(Jr3Error::NotStarted)?;
        Ok(scale.map(|s| s * f64::from(regs::FULL_SCALE_COUNTS)))
    }

    /// The DSP's recommended maximum full scales (no loss of resolution), fx..mz.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn max_full_scales(&mut self) -> Result<[i16; 6], Jr3Error> {
        self.check_connected()?;
        Ok(self.six(regs::MAX_FULL_SCALE))
    }

    /// The DSP's recommended minimum full scales (no premature saturation), fx..mz.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn min_full_scales(&mut self) -> Result<[i16; 6], Jr3Error> {
        self.check_connected()?;
        Ok(self.six(regs::MIN_FULL_SCALE))
    }

    /// Set new full scales (fx..mz, in the sensor's [`Units`]) with command 0x0a00, then
    /// take the scaling from what the DSP reports in use.
    ///
    /// # Errors
    /// [`Jr3Error::OutOfRange`] for a non-positive value (nothing is written), the
    /// command's error.
    pub fn set_full_scales(&mut self, full_scales: [i16; 6]) -> Result<(), Jr3Error> {
        if full_scales.iter().any(|&v| v <= 0) {
            return Err(Jr3Error::OutOfRange { what: "full scale not positive" });
        }
        self.check_connected()?;
        self.write_six(regs::FULL_SCALE, full_scales);
        self.command(regs::CMD_SET_FULL_SCALES)?;
        if let Some(factors) = self.factors {
            let now = self.six(regs::FULL_SCALE);
            self.si_per_count = Some(Self::scale_of(now, factors)?);
        }
        Ok(())
    }

    /// Sensor serial number.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn serial_number(&mut self) -> Result<u16, Jr3Error> {
        self.check_connected()?;
        Ok(self.word(regs::SERIAL_NO))
    }

    /// Sensor model number.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn model_number(&mut self) -> Result<u16, Jr3Error> {
        self.check_connected()?;
        Ok(self.word(regs::MODEL_NO))
    }

    /// The sensor's units.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn units(&mut self) -> Result<Units, Jr3Error> {
        self.check_connected()?;
        Ok(Units::from_word(self.word(regs::UNITS)))
    }

    /// The firmware's copyright notice: the high byte of each of its 24 words.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn copyright(&mut self) -> Result<[u8; regs::COPYRIGHT_WORDS], Jr3Error> {
        self.check_connected()?;
        let mut out = [0u8; regs::COPYRIGHT_WORDS];
        for (i, c) in (0u16..).zip(out.iter_mut()) {
            *c = (self.word(regs::COPYRIGHT + i) >> 8) as u8;
        }
        Ok(out)
    }

    /// The status words alone, as [`WrenchSample::status`] reports them.
    ///
    /// # Errors
    /// [`Jr3Error::Disconnected`].
    pub fn sensor_status(&mut self) -> Result<SensorStatus, Jr3Error> {
        let errors = self.word(regs::ERRORS);
        let warnings = self.word(regs::WARNINGS);
        if errors == 0xffff && warnings == 0xffff {
            return Err(Jr3Error::Disconnected);
        }
        Ok(Self::status_of(errors, warnings))
    }

    fn status_of(errors: u16, warnings: u16) -> SensorStatus {
        SensorStatus {
            saturated: AxisMask((errors & AXIS_BITS) as u8),
            near_saturation: AxisMask((warnings & AXIS_BITS) as u8),
            // Every other bit of the errors word, undefined ones included: nothing dropped.
            flags: StatusFlags(errors & !AXIS_BITS),
        }
    }

    /// Count consecutive reads that saw count1 unchanged.
    fn note_count1(&mut self, count1: u16, errors: u16) -> Result<(), Jr3Error> {
        self.stale.note(count1, u32::from(self.config.stale_reads)).map_err(|s| Jr3Error::Stale {
            counter: count1,
            reads: u16::try_from(s.reads).unwrap_or(u16::MAX),
            errors,
        })
    }

    fn counter_word(stage: FilterStage) -> u16 {
        match stage.index() {
            0 => regs::COUNT1,
            k => regs::count(k),
        }
    }

    fn read_sample(&mut self) -> Result<WrenchSample, Jr3Error> {
        let scale = self.si_per_count.ok_or(Jr3Error::NotStarted)?;
        let errors = self.word(regs::ERRORS);
        let warnings = self.word(regs::WARNINGS);
        if errors == 0xffff && warnings == 0xffff {
            return Err(Jr3Error::Disconnected);
        }
        let count1 = self.word(regs::COUNT1);
        self.note_count1(count1, errors)?;

        // The DSP writes while we read: if the filter's counter moved during the six reads,
        // read once more (bounded: one retry, the sample is then at most one update old).
        let block = regs::filter(self.filter.index());
        let counter_word = Self::counter_word(self.filter);
        let mut counter = if counter_word == regs::COUNT1 { count1 } else { self.word(counter_word) };
        let mut raw = self.six(block);
        let after = self.word(counter_word);
        if after != counter {
            raw = self.six(block);
            counter = after;
        }

        let mut wrench = [0.0; 6];
        for ((w, &r), &s) in wrench.iter_mut().zip(raw.iter()).zip(scale.iter()) {
            *w = f64::from(r) * s;
        }
        Ok(WrenchSample { wrench_sensor: wrench, counter, status: Self::status_of(errors, warnings) })
    }

    fn tare_now(&mut self) -> Result<(), Jr3Error> {
        if self.si_per_count.is_none() {
            return Err(Jr3Error::NotStarted);
        }
        let status = self.sensor_status()?;
        let errors = status.flags.0 | u16::from(status.saturated.0);
        let f = status.flags;
        if f.contains(StatusFlags::WATCHDOG) || f.contains(StatusFlags::WATCHDOG2) {
            let model = self.word(regs::MODEL_NO);
            let serial = self.word(regs::SERIAL_NO);
            return Err(Jr3Error::SensorNotReady { errors, model, serial });
        }
        if f.contains(StatusFlags::MEMORY_ERROR) || f.contains(StatusFlags::CAL_CRC_BAD) {
            return Err(Jr3Error::DeviceFault { errors });
        }
        if f.contains(StatusFlags::SYSTEM_BUSY) {
            return Err(Jr3Error::SystemBusy);
        }
        if !status.saturated.is_empty() {
            return Err(Jr3Error::Saturated { axes: status.saturated });
        }
        // The DSP's rule: to zero future decoupled data, write offsets + current data.
        // The data are the selected stage's, so the stage the caller reads reads zero (JR3's
        // own library uses filter 2; at a steady load every stage agrees).
        let old = self.six(regs::OFFSETS);
        let data = self.six(regs::filter(self.filter.index()));
        let mut new = [0i16; 6];
        for ((n, &o), &d) in new.iter_mut().zip(old.iter()).zip(data.iter()) {
            *n = o.checked_add(d).ok_or(Jr3Error::OutOfRange { what: "tare offset beyond 16 bits" })?;
        }
        self.write_six(regs::OFFSETS, new);
        self.command(regs::CMD_SET_OFFSETS)
    }
}

impl<M> ErrorType for Jr3<M> {
    type Error = Jr3Error;
}

impl<M: Mmio> ForceTorqueSensor for Jr3<M> {
    /// The selected filter's six values in SI with that filter's counter (count1 for F0)
    /// and the status words. Saturation, near saturation, watchdogs, busy and the other
    /// flags come back in the status, with the data; the read never blocks (at most 17
    /// register reads, with one re-read of the data if the DSP updated them meanwhile).
    ///
    /// # Errors
    /// [`Jr3Error::NotStarted`], [`Jr3Error::Disconnected`], [`Jr3Error::Stale`].
    fn read_wrench(&mut self) -> Result<WrenchSample, Jr3Error> {
        self.read_sample()
    }

    /// Offsets := offsets + the selected stage's current data, then set offsets (0x0700).
    ///
    /// # Errors
    /// [`Jr3Error::NotStarted`], [`Jr3Error::SensorNotReady`] (watchdog),
    /// [`Jr3Error::DeviceFault`], [`Jr3Error::SystemBusy`], [`Jr3Error::Saturated`],
    /// [`Jr3Error::OutOfRange`] (the sum overflows 16 bits), or the command's error
    /// ([`Jr3Error::Timeout`] within [`Jr3Config::max_polls`]).
    fn tare(&mut self) -> Result<(), Jr3Error> {
        self.tare_now()
    }

    /// Select F0..F6 (no register access: every stage is always computed).
    fn set_filter(&mut self, stage: FilterStage) -> Result<(), Jr3Error> {
        self.filter = stage;
        Ok(())
    }

    fn filter(&self) -> FilterStage {
        self.filter
    }
}
