//! The headmon device logic: the thesis's task organisation (§4.4, Figures 4.9–4.13) as plain
//! state machines that a platform drives — the RTIC board app, the QEMU app and the host
//! simulator all run this same code.
//!
//! | thesis task (priority)       | here                                   | platform calls it   |
//! |------------------------------|----------------------------------------|---------------------|
//! | wireless receive (highest)   | [`Device::on_rx`], [`RxState`]         | on UART bytes       |
//! | data process                 | [`Device::on_sample`], [`ProcessMode`] | every 10 ms (100 Hz)|
//! | wireless transmit (10 Hz)    | [`Device::transmit`], [`TxState`]      | when `tx_ready`     |
//! | idle / record                | [`RecordState`], [`SdOp`] queue        | storage task drains |
//!
//! No I/O happens here: bytes to send go into a byte queue the platform drains to the UART
//! ([`Device::tx_pop`]), card operations into a queue the storage task drains
//! ([`Device::sd_pop`]). Every host command is answered as `schemas/device-protocol.md` says.
#![cfg_attr(not(test), no_std)]
// index loops read like the equations they implement
#![allow(clippy::needless_range_loop)]

pub mod dsp;
pub mod synth;

use heapless::Deque;
use protocol::packet::{
    self, error_code, PacketType, Payload, Status, MAX_FRAME, STATE_ORIENTATION_MODE,
};
use protocol::packet::{STATE_RECORDING, STATE_TRANSMITTING};
use protocol::sdlog::{BlockAssembler, LogHeader, BLOCK_SIZE, FLAG_TIME_SYNCED, HEADER_SIZE};
use protocol::{Descriptor, RawSample, StreamDecoder};

/// Samples per SAMPLES / ORIENTATION packet: 10 Hz transmission of 100 Hz data (thesis §4.4).
pub const SAMPLES_PER_PACKET: usize = 10;
/// The sampling period, µs (100 Hz). The thesis set its data-process task period to 9 ms
/// (§4.4.1, how it was timed is not said); here a hardware timer (SysTick / TIM) paces
/// exactly 10 ms.
pub const SAMPLE_PERIOD_US: u32 = 10_000;
/// Receive time-out (Figure 4.13: "until the reception is complete or the allocated time runs
/// out"), in sample periods: 50 ms, longer than a whole 248-byte frame at 115200 baud (22 ms).
pub const RX_TIMEOUT_SAMPLES: u32 = 5;

/// Figure 4.10, the idle task: the signal *Record* moves it through four states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordState {
    Idle,
    /// START_RECORD seen: a file header is queued, blocks follow.
    Opening,
    Recording,
    /// STOP_RECORD seen: the partial block and the close are queued.
    Closing,
}

/// Figure 4.11, the data process task: wait for the sample tick, then store raw samples or
/// compute orientation (signal *CO*).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProcessMode {
    Raw,
    ComputeOrientation,
}

/// Figure 4.12, the wireless transmission task: two states, signal *Tx*.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TxState {
    Wait,
    Transmit,
}

/// Figure 4.13, the wireless receive task: wait for *RxStart*, then receive until the frame is
/// complete or the time-out runs out, then process the command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxState {
    Wait,
    Receiving { since: u32 },
}

/// One operation for the storage task (the platform's SD card / file system).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SdOp {
    /// Create file `file_index` of session `session_id` and write this header.
    Open {
        session_id: u32,
        file_index: u16,
        header: [u8; HEADER_SIZE],
    },
    /// Append one block to the open file.
    Block([u8; BLOCK_SIZE]),
    /// Close (sync) the open file.
    Close,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    pub descriptor: Descriptor,
    pub calibration: dsp::Calibration,
    pub noise: dsp::KfNoise,
    /// Roll/pitch form of the orientation filter (schemas/kalman.md).
    pub tilt: dsp::Tilt,
    /// The platform has a card: START_RECORD answers ERROR 3 (SD failure) otherwise.
    pub has_storage: bool,
    /// Start a new file after this many blocks (0: one file per session). 13 333 blocks ≈ 1 h.
    pub blocks_per_file: u32,
    /// Mixed into the session id (e.g. the chip's unique id).
    pub session_seed: u32,
    /// A STATUS packet every this many samples while transmitting (0: never).
    pub status_every: u32,
}

impl Config {
    pub const fn new(descriptor: Descriptor) -> Self {
        Config {
            descriptor,
            calibration: dsp::Calibration::nominal(&descriptor),
            noise: dsp::KfNoise::DEFAULT,
            tilt: dsp::Tilt::Euler,
            has_storage: true,
            blocks_per_file: 13_333,
            session_seed: 0x4D48_0001,
            status_every: 100,
        }
    }
}

/// What the platform should do after [`Device::on_sample`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Events {
    /// A packet's worth of data is ready: run the transmit task.
    pub tx_ready: bool,
    /// Card operations are queued: run the storage task.
    pub sd_ready: bool,
}

/// Counters for STATUS and for tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Samples not logged or not sent because a queue was full or the sensor read failed.
    pub dropped_samples: u32,
    pub sd_blocks_written: u32,
    pub sd_errors: u16,
    pub commands: u32,
    pub frames_sent: u32,
    /// Frames not queued because the transmit queue was full.
    pub tx_overflows: u32,
}

/// The device. `TXQ`: bytes of the transmit queue; `SDQ`: card operations that may wait.
pub struct Device<const TXQ: usize, const SDQ: usize> {
    pub cfg: Config,
    sample_index: u32,
    tx_seq: u16,
    pub record: RecordState,
    pub mode: ProcessMode,
    pub tx: TxState,
    pub rx: RxState,
    transmitting: bool,
    decoder: StreamDecoder,
    rx_last: u32,
    // time
    time_offset_ns: i64,
    time_synced: bool,
    // data process
    fir: dsp::Fir<6>,
    fir_ready: bool,
    kf: dsp::OrientationKf,
    batch: [RawSample; SAMPLES_PER_PACKET],
    quats: [[i16; 4]; SAMPLES_PER_PACKET],
    batch_len: usize,
    batch_first: u32,
    batch_mode: ProcessMode,
    ready: bool,
    since_status: u32,
    // record
    asm: BlockAssembler,
    session_id: u32,
    file_index: u16,
    blocks_in_file: u32,
    // queues
    txq: Deque<u8, TXQ>,
    sdq: Deque<SdOp, SDQ>,
    pub counters: Counters,
    /// Set while a local (button / power-on) command runs: its answer is not sent.
    quiet: bool,
}

impl<const TXQ: usize, const SDQ: usize> Device<TXQ, SDQ> {
    /// A `const fn`, so a platform with little RAM can place the device in a static
    /// (`static mut DEV: Device<..> = Device::new(CFG)`) instead of building it on the stack.
    /// The FIR taps are computed on first use.
    pub const fn new(cfg: Config) -> Self {
        let fs = cfg.descriptor.sample_rate_mhz as f32 / 1000.0;
        Device {
            cfg,
            sample_index: 0,
            tx_seq: 0,
            record: RecordState::Idle,
            mode: ProcessMode::Raw,
            tx: TxState::Wait,
            rx: RxState::Wait,
            transmitting: false,
            decoder: StreamDecoder::new(),
            rx_last: 0,
            time_offset_ns: 0,
            time_synced: false,
            fir: dsp::Fir::new([0.0; dsp::FIR_TAPS]),
            fir_ready: false,
            kf: dsp::OrientationKf::new(1.0 / fs, cfg.noise, cfg.tilt),
            batch: [[0; 9]; SAMPLES_PER_PACKET],
            quats: [[0; 4]; SAMPLES_PER_PACKET],
            batch_len: 0,
            batch_first: 0,
            batch_mode: ProcessMode::Raw,
            ready: false,
            since_status: 0,
            asm: BlockAssembler::new(0),
            session_id: 0,
            file_index: 0,
            blocks_in_file: 0,
            txq: Deque::new(),
            sdq: Deque::new(),
            counters: Counters {
                dropped_samples: 0,
                sd_blocks_written: 0,
                sd_errors: 0,
                commands: 0,
                frames_sent: 0,
                tx_overflows: 0,
            },
            quiet: false,
        }
    }

    /// Index of the next sample period (counts every period since power-on).
    pub fn sample_index(&self) -> u32 {
        self.sample_index
    }

    /// State bits as DEVICE_INFO and STATUS report them.
    pub fn state_bits(&self) -> u8 {
        let mut s = 0;
        if matches!(self.record, RecordState::Opening | RecordState::Recording) {
            s |= STATE_RECORDING;
        }
        if self.transmitting {
            s |= STATE_TRANSMITTING;
        }
        if self.mode == ProcessMode::ComputeOrientation {
            s |= STATE_ORIENTATION_MODE;
        }
        s
    }

    pub fn is_transmitting(&self) -> bool {
        self.transmitting
    }

    /// Decoder accounting of the command link.
    pub fn rx_stats(&self) -> protocol::StreamStats {
        self.decoder.stats
    }

    /// Unix time of sample index 0 (ns) and whether TIME_SYNC set it.
    pub fn start_time_ns(&self) -> (i64, bool) {
        (self.time_offset_ns, self.time_synced)
    }

    /// The latest orientation estimate (roll, pitch, yaw), rad.
    pub fn orientation_rpy(&self) -> [f32; 3] {
        self.kf.angle
    }

    // --- transmit queue ---------------------------------------------------------------

    fn next_seq(&mut self) -> u16 {
        let s = self.tx_seq;
        self.tx_seq = self.tx_seq.wrapping_add(1);
        s
    }

    /// Queue one frame built by `build` (which gets the sequence number). Whole frames only:
    /// a frame that does not fit is dropped and counted, never sent in part.
    fn send(
        &mut self,
        build: impl FnOnce(u16, &mut [u8]) -> Result<usize, packet::EncodeError>,
    ) -> bool {
        if self.quiet {
            return true;
        }
        let mut buf = [0u8; MAX_FRAME];
        let seq = self.tx_seq;
        let n = match build(seq, &mut buf) {
            Ok(n) => n,
            Err(_) => return false,
        };
        if TXQ - self.txq.len() < n {
            self.counters.tx_overflows += 1;
            return false;
        }
        self.next_seq();
        for &b in &buf[..n] {
            let _ = self.txq.push_back(b);
        }
        self.counters.frames_sent += 1;
        true
    }

    /// Next byte for the UART, if any.
    pub fn tx_pop(&mut self) -> Option<u8> {
        self.txq.pop_front()
    }

    /// Move up to `out.len()` queued bytes into `out` (for a DMA transfer); returns the count.
    pub fn tx_take(&mut self, out: &mut [u8]) -> usize {
        let mut n = 0;
        while n < out.len() {
            match self.txq.pop_front() {
                Some(b) => {
                    out[n] = b;
                    n += 1;
                }
                None => break,
            }
        }
        n
    }

    pub fn tx_pending(&self) -> usize {
        self.txq.len()
    }

    // --- storage queue ------------------------------------------------------------------

    /// Next card operation for the storage task.
    pub fn sd_pop(&mut self) -> Option<SdOp> {
        self.sdq.pop_front()
    }

    pub fn sd_pending(&self) -> usize {
        self.sdq.len()
    }

    /// The storage task reports the outcome of an operation.
    pub fn sd_result(&mut self, op_was_block: bool, ok: bool) {
        if ok {
            if op_was_block {
                self.counters.sd_blocks_written += 1;
            }
        } else {
            self.counters.sd_errors = self.counters.sd_errors.saturating_add(1);
            // a failing card stops the recording (the host sees it in STATUS / DEVICE_INFO)
            if matches!(self.record, RecordState::Opening | RecordState::Recording) {
                self.record = RecordState::Idle;
                self.sdq.clear();
            }
        }
    }

    fn header(&self, first_block_seq: u32) -> [u8; HEADER_SIZE] {
        let mut h = LogHeader::new(self.cfg.descriptor);
        h.session_id = self.session_id;
        h.file_index = self.file_index;
        h.start_time_ns = self.time_offset_ns;
        h.flags = if self.time_synced {
            FLAG_TIME_SYNCED
        } else {
            0
        };
        h.first_block_seq = first_block_seq;
        h.encode()
    }

    fn sd_push(&mut self, op: SdOp) -> bool {
        self.sdq.push_back(op).is_ok()
    }

    fn start_record(&mut self) -> Result<(), u8> {
        if !self.cfg.has_storage {
            return Err(error_code::SD_FAILURE);
        }
        match self.record {
            RecordState::Opening | RecordState::Recording => return Ok(()),
            RecordState::Closing => return Err(error_code::BUSY),
            RecordState::Idle => {}
        }
        if SDQ - self.sdq.len() < 2 {
            return Err(error_code::BUSY);
        }
        // a new session: random-ish id, block sequence from 0, file 0
        let mut x = self.cfg.session_seed
            ^ self.sample_index.wrapping_mul(0x9E37_79B9)
            ^ (self.time_offset_ns as u32);
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.session_id = x;
        self.file_index = 0;
        self.blocks_in_file = 0;
        self.asm = BlockAssembler::new(0);
        let header = self.header(0);
        self.sd_push(SdOp::Open {
            session_id: self.session_id,
            file_index: 0,
            header,
        });
        self.record = RecordState::Opening;
        Ok(())
    }

    fn stop_record(&mut self) {
        if !matches!(self.record, RecordState::Opening | RecordState::Recording) {
            return;
        }
        self.record = RecordState::Closing;
        let mut blk = [0u8; BLOCK_SIZE];
        if self.asm.flush(&mut blk) && !self.sd_push(SdOp::Block(blk)) {
            self.counters.dropped_samples += 1;
        }
        // Close must always fit: it is what makes the file complete
        if !self.sd_push(SdOp::Close) {
            let _ = self.sdq.pop_back();
            let _ = self.sd_push(SdOp::Close);
        }
        self.record = RecordState::Idle;
    }

    fn log_block(&mut self, blk: [u8; BLOCK_SIZE], count: u32) {
        if self.cfg.blocks_per_file > 0 && self.blocks_in_file >= self.cfg.blocks_per_file {
            if SDQ - self.sdq.len() >= 3 {
                self.sd_push(SdOp::Close);
                self.file_index = self.file_index.wrapping_add(1);
                self.blocks_in_file = 0;
                // the block being logged is the first of the new file
                let header = self.header(self.asm.next_seq.wrapping_sub(1));
                self.sd_push(SdOp::Open {
                    session_id: self.session_id,
                    file_index: self.file_index,
                    header,
                });
            } else {
                self.counters.dropped_samples += count;
                return;
            }
        }
        if self.sd_push(SdOp::Block(blk)) {
            self.blocks_in_file += 1;
        } else {
            self.counters.dropped_samples += count;
        }
    }

    // --- data process task (Figure 4.11) --------------------------------------------------

    /// One sample period: `Some(raw)` from the sensors, or `None` when the read failed (the
    /// index is used up and the loss counted, so the host sees a gap, never an invented value).
    pub fn on_sample(&mut self, raw: Option<RawSample>) -> Events {
        let idx = self.sample_index;
        self.sample_index = self.sample_index.wrapping_add(1);
        let mut ev = Events::default();
        self.rx_tick(idx);
        let raw = match raw {
            Some(r) => r,
            None => {
                self.counters.dropped_samples += 1;
                return ev;
            }
        };
        // store (idle task's Record signal)
        if matches!(self.record, RecordState::Opening | RecordState::Recording) {
            self.record = RecordState::Recording;
            let mut blk = [0u8; BLOCK_SIZE];
            let before = self.asm.pending() as u32;
            if self.asm.push(idx, raw, &mut blk) == 1 {
                let n = if self.asm.pending() == 0 {
                    before + 1
                } else {
                    before
                };
                self.log_block(blk, n);
            }
        }
        // process
        let q = if self.mode == ProcessMode::ComputeOrientation {
            Some(self.orientation_step(&raw))
        } else {
            None
        };
        // batch for the transmit task
        if self.transmitting {
            if !self.ready
                && self.batch_len > 0
                && (self.batch_mode != self.mode
                    || idx != self.batch_first.wrapping_add(self.batch_len as u32))
            {
                // a mode change or a gap closes the batch: queue it short, now
                self.ready = true;
                self.transmit_batch();
            }
            if self.ready {
                // the transmit task has not taken the last batch: it is lost
                self.counters.dropped_samples += self.batch_len as u32;
                self.batch_len = 0;
                self.ready = false;
            }
            if self.batch_len == 0 {
                self.batch_first = idx;
                self.batch_mode = self.mode;
            }
            match q {
                Some(q) => self.quats[self.batch_len] = q,
                None => self.batch[self.batch_len] = raw,
            }
            self.batch_len += 1;
            if self.batch_len == SAMPLES_PER_PACKET {
                self.ready = true;
                self.tx = TxState::Transmit;
                ev.tx_ready = true;
            }
            self.since_status += 1;
        }
        ev.sd_ready = !self.sdq.is_empty();
        ev
    }

    /// Calibration, FIR on accelerometer and magnetometer, Kalman filter → Q14 quaternion.
    pub fn orientation_step(&mut self, raw: &RawSample) -> [i16; 4] {
        if !self.fir_ready {
            let fs = self.cfg.descriptor.sample_rate_mhz as f32 / 1000.0;
            self.fir
                .set_taps(dsp::kaiser_lowpass(dsp::FIR_CUTOFF_HZ, fs, dsp::FIR_BETA));
            self.fir_ready = true;
        }
        let (a, g, m) = self.cfg.calibration.apply(raw);
        let f = self.fir.push([a[0], a[1], a[2], m[0], m[1], m[2]]);
        let rpy = self.kf.update(g, [f[0], f[1], f[2]], [f[3], f[4], f[5]]);
        dsp::quat_q14(dsp::quat_from_rpy(rpy))
    }

    // --- wireless transmit task (Figure 4.12) ---------------------------------------------

    /// Queue the ready SAMPLES or ORIENTATION packet (and a STATUS packet when due).
    pub fn transmit(&mut self) {
        self.transmit_batch();
        if self.cfg.status_every > 0 && self.since_status >= self.cfg.status_every {
            self.since_status = 0;
            let st = Status {
                sample_index: self.sample_index,
                state: self.state_bits(),
                battery_mv: 0,
                dropped_samples: self.counters.dropped_samples,
                sd_blocks_written: self.counters.sd_blocks_written,
                sd_errors: self.counters.sd_errors,
            };
            self.send(|seq, out| packet::status_frame(seq, &st, out));
        }
        self.tx = TxState::Wait;
    }

    fn transmit_batch(&mut self) {
        if self.ready && self.batch_len > 0 {
            let (first, n) = (self.batch_first, self.batch_len);
            let ok = if self.batch_mode == ProcessMode::ComputeOrientation {
                let quats = self.quats;
                self.send(|seq, out| packet::orientation_frame(seq, first, &quats[..n], out))
            } else {
                let batch = self.batch;
                self.send(|seq, out| packet::samples_frame(seq, first, &batch[..n], out))
            };
            if !ok {
                self.counters.dropped_samples += n as u32;
            }
            self.batch_len = 0;
        }
        self.ready = false;
    }

    // --- wireless receive task (Figure 4.13) ----------------------------------------------

    fn rx_tick(&mut self, now: u32) {
        if let RxState::Receiving { since } = self.rx {
            if now.wrapping_sub(since) >= RX_TIMEOUT_SAMPLES {
                let mut cmds: heapless::Vec<(u8, u16, [u8; 8], usize), 4> = heapless::Vec::new();
                self.decoder.expire(|f| {
                    let mut p = [0u8; 8];
                    let n = f.payload.len().min(8);
                    p[..n].copy_from_slice(&f.payload[..n]);
                    let _ = cmds.push((f.ptype, f.seq, p, f.payload.len()));
                });
                for (t, s, p, n) in cmds {
                    self.handle(t, s, &p[..n.min(8)], n);
                }
                self.rx = if self.decoder.pending() > 1 {
                    RxState::Receiving { since: now }
                } else {
                    RxState::Wait
                };
            }
        }
    }

    /// Bytes from the radio UART: decode, and answer every command.
    pub fn on_rx(&mut self, data: &[u8]) {
        // Commands carry at most 8 payload bytes; longer (device-to-host) frames are answered
        // by type alone, so a small copy per frame is enough.
        let mut cmds: heapless::Vec<(u8, u16, [u8; 8], usize), 32> = heapless::Vec::new();
        for chunk in data.chunks(1) {
            self.decoder.feed(chunk, |f| {
                let mut p = [0u8; 8];
                let n = f.payload.len().min(8);
                p[..n].copy_from_slice(&f.payload[..n]);
                let _ = cmds.push((f.ptype, f.seq, p, f.payload.len()));
            });
            for (t, s, p, n) in core::mem::take(&mut cmds) {
                self.handle(t, s, &p[..n.min(8)], n);
            }
        }
        self.rx = if self.decoder.pending() > 1 {
            match self.rx {
                RxState::Receiving { since } => RxState::Receiving { since },
                RxState::Wait => RxState::Receiving {
                    since: self.sample_index,
                },
            }
        } else {
            RxState::Wait
        };
        self.rx_last = self.sample_index;
    }

    /// A command from the device itself (a button, power-on defaults, the end of a host-sim
    /// run): handled exactly like one from the host, but its answer is not sent.
    pub fn local_command(&mut self, ptype: u8, payload: &[u8]) {
        self.quiet = true;
        self.handle(ptype, 0, payload, payload.len());
        self.counters.commands -= 1;
        self.quiet = false;
    }

    fn ack(&mut self, t: u8, s: u16) {
        self.send(|seq, out| packet::ack_frame(seq, t, s, out));
    }

    fn error(&mut self, code: u8, t: u8, s: u16) {
        self.send(|seq, out| packet::error_frame(seq, code, t, s, out));
    }

    /// Process one CRC-valid frame from the host. `payload` holds up to 8 bytes of a payload
    /// of `len` bytes.
    fn handle(&mut self, ptype: u8, seq: u16, payload: &[u8], len: usize) {
        self.counters.commands += 1;
        if !PacketType::from_u8(ptype).is_some_and(|t| t.is_command()) {
            return self.error(error_code::UNKNOWN_COMMAND, ptype, seq);
        }
        if len > 8 {
            return self.error(error_code::BAD_PAYLOAD, ptype, seq);
        }
        let p = match packet::decode_payload(ptype, payload) {
            Ok(p) => p,
            Err(_) => return self.error(error_code::BAD_PAYLOAD, ptype, seq),
        };
        match p {
            Payload::StopRecord => {
                self.stop_record();
                self.ack(ptype, seq);
            }
            Payload::StartRecord => match self.start_record() {
                Ok(()) => self.ack(ptype, seq),
                Err(code) => self.error(code, ptype, seq),
            },
            Payload::StopTransmit => {
                if self.transmitting {
                    // send what is batched, then stop
                    self.ready = self.batch_len > 0;
                    self.transmit();
                }
                self.transmitting = false;
                self.ack(ptype, seq);
            }
            Payload::StartTransmit => {
                if !self.transmitting {
                    self.transmitting = true;
                    self.batch_len = 0;
                    self.ready = false;
                    self.since_status = 0;
                }
                self.ack(ptype, seq);
            }
            Payload::ComputeOrientation { enable } => {
                let new = match enable {
                    0 => ProcessMode::Raw,
                    1 => ProcessMode::ComputeOrientation,
                    _ => return self.error(error_code::BAD_PAYLOAD, ptype, seq),
                };
                if new != self.mode && new == ProcessMode::ComputeOrientation {
                    self.fir.reset();
                    self.kf.reset();
                }
                self.mode = new;
                self.ack(ptype, seq);
            }
            Payload::GetInfo => {
                let (d, i, s) = (self.cfg.descriptor, self.sample_index, self.state_bits());
                self.send(|seq, out| packet::device_info_frame(seq, &d, i, s, out));
            }
            Payload::TimeSync { host_time_ns } => {
                let i = self.sample_index;
                let period = self.cfg.descriptor.sample_period_ns() as i64;
                self.time_offset_ns = host_time_ns.wrapping_sub(i as i64 * period);
                self.time_synced = true;
                self.send(|seq, out| packet::time_sync_reply_frame(seq, host_time_ns, i, out));
            }
            _ => self.error(error_code::UNKNOWN_COMMAND, ptype, seq),
        }
    }
}
