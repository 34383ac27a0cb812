//! host-sim: the headmon device logic on a PC, for tests and demos without hardware or QEMU.
//!
//! It runs the same `device` crate as the firmware, paced at 100 Hz by the host clock (or as
//! fast as possible with `--fast`), fed by the deterministic synthetic motion, speaks the
//! protocol on stdin/stdout or on a pseudo-terminal (`--pty` prints `PTY /dev/pts/N` on
//! stdout), and writes the SD-card log files (our format, one file per `SdOp::Open`) into a
//! directory, named as the board names them on the card's FAT: `SSSSSSSS.NNN` (session id in
//! hex, file index).
//!
//! ```text
//! host-sim --pty --sd-dir logs/                 # then: headmon ingest --port /dev/pts/N ...
//! host-sim --fast --record --duration 60 --sd-dir logs/ --samples-csv logs/samples.csv
//! host-sim synth --first 0 --count 500          # the synthetic samples, as CSV
//! ```
use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::os::fd::{FromRawFd, RawFd};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use device::{synth::Synth, Config, Device, RecordState, SdOp};
use protocol::Descriptor;

const USAGE: &str =
    "usage: host-sim [--pty | --stdio | --no-link] [--sd-dir DIR] [--record] [--transmit]
                [--orientation] [--duration SECONDS] [--fast] [--samples-csv FILE]
                [--blocks-per-file N] [--seed N] [--device-id ID] [--tilt euler|thesis]
       host-sim synth [--first N] [--count N] [--seed N]
       host-sim fir                 # the on-device FIR taps

  --pty              speak the protocol on a new pseudo-terminal; prints 'PTY <path>' on stdout
  --stdio            speak it on stdin/stdout (default)
  --no-link          no link at all (with --record: just write SD logs)
  --sd-dir DIR       write SD log files here (default: no card; START_RECORD answers ERROR 3)
  --record           start recording at power-on (as if START_RECORD arrived)
  --transmit         start transmitting at power-on
  --orientation      start in compute-orientation mode
  --duration S       stop after S seconds of device time (stops recording, closes files)
  --fast             do not wait for the clock (run as fast as possible)
  --samples-csv FILE every sample given to the device while recording: index + 9 counts
  --blocks-per-file N  start a new log file every N blocks (default 13333, about an hour)
  --seed N           seed of the synthetic motion (default 1)
  --device-id ID     the descriptor's device id (default HM-SIM)
  --tilt FORM        roll/pitch of the orientation filter: euler (default, atan2) or thesis
                     (eqs. 11-12 as printed); schemas/kalman.md";

#[derive(PartialEq)]
enum Link {
    Stdio,
    Pty,
    None,
}

struct Opts {
    link: Link,
    sd_dir: Option<PathBuf>,
    record: bool,
    transmit: bool,
    orientation: bool,
    duration: Option<f64>,
    fast: bool,
    samples_csv: Option<PathBuf>,
    blocks_per_file: u32,
    seed: u32,
    device_id: String,
    tilt: device::dsp::Tilt,
}

fn die(msg: &str) -> ! {
    eprintln!("host-sim: {msg}");
    std::process::exit(2)
}

fn parse<T: std::str::FromStr>(v: Option<String>, name: &str) -> T {
    v.and_then(|s| s.parse().ok())
        .unwrap_or_else(|| die(&format!("{name} needs a number\n{USAGE}")))
}

fn synth_main(args: Vec<String>) {
    let mut it = args.into_iter();
    let (mut first, mut count, mut seed) = (0u32, 100u32, 1u32);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--first" => first = parse(it.next(), "--first"),
            "--count" => count = parse(it.next(), "--count"),
            "--seed" => seed = parse(it.next(), "--seed"),
            _ => die(USAGE),
        }
    }
    let s = Synth::new(&Descriptor::thesis_default(), seed);
    let out = io::stdout();
    let mut w = BufWriter::new(out.lock());
    let _ = writeln!(w, "sample_index,ax,ay,az,gx,gy,gz,mx,my,mz");
    for i in first..first.wrapping_add(count) {
        let r = s.sample(i);
        let line = writeln!(
            w,
            "{i},{},{},{},{},{},{},{},{},{}",
            r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]
        );
        if line.is_err() {
            return; // a closed pipe (| head) ends the listing
        }
    }
    let _ = w.flush();
}

/// A pseudo-terminal in raw mode; the master is non-blocking. The slave stays open here too,
/// so the line discipline never echoes or mangles bytes and reads never fail before a client
/// opens it.
fn open_pty() -> (RawFd, RawFd, String) {
    unsafe {
        let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY);
        if m < 0 || libc::grantpt(m) != 0 || libc::unlockpt(m) != 0 {
            die(&format!(
                "cannot open a pseudo-terminal: {}",
                io::Error::last_os_error()
            ));
        }
        let mut name = [0 as libc::c_char; 128];
        if libc::ptsname_r(m, name.as_mut_ptr(), name.len()) != 0 {
            die("ptsname failed");
        }
        let path = std::ffi::CStr::from_ptr(name.as_ptr())
            .to_string_lossy()
            .into_owned();
        let s = libc::open(name.as_ptr(), libc::O_RDWR | libc::O_NOCTTY);
        if s < 0 {
            die(&format!(
                "cannot open {path}: {}",
                io::Error::last_os_error()
            ));
        }
        for fd in [m, s] {
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(fd, &mut t) == 0 {
                libc::cfmakeraw(&mut t);
                libc::tcsetattr(fd, libc::TCSANOW, &t);
            }
        }
        let fl = libc::fcntl(m, libc::F_GETFL);
        libc::fcntl(m, libc::F_SETFL, fl | libc::O_NONBLOCK);
        (m, s, path)
    }
}

struct Card {
    dir: PathBuf,
    file: Option<(PathBuf, BufWriter<File>)>,
    files: u32,
}

impl Card {
    /// Apply one card operation; returns whether it succeeded.
    fn apply(&mut self, op: SdOp) -> bool {
        let r: io::Result<()> = (|| {
            match op {
                SdOp::Open {
                    session_id,
                    file_index,
                    header,
                } => {
                    let path = self
                        .dir
                        .join(format!("{session_id:08X}.{:03}", file_index % 1000));
                    let mut f = BufWriter::new(File::create(&path)?);
                    f.write_all(&header)?;
                    self.file = Some((path, f));
                    self.files += 1;
                }
                SdOp::Block(b) => {
                    let (_, f) = self
                        .file
                        .as_mut()
                        .ok_or_else(|| io::Error::other("no open file"))?;
                    f.write_all(&b)?;
                }
                SdOp::Close => {
                    if let Some((_, mut f)) = self.file.take() {
                        f.flush()?;
                        f.get_ref().sync_all()?;
                    }
                }
            }
            Ok(())
        })();
        if let Err(e) = &r {
            eprintln!("host-sim: card error: {e}");
        }
        r.is_ok()
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(|s| s.as_str()) == Some("synth") {
        args.remove(0);
        return synth_main(args);
    }
    if args.first().map(|s| s.as_str()) == Some("fir") {
        // the on-device FIR taps (f32), one per line
        let mut w = io::stdout().lock();
        for t in
            device::dsp::kaiser_lowpass(device::dsp::FIR_CUTOFF_HZ, 100.0, device::dsp::FIR_BETA)
        {
            if writeln!(w, "{t:e}").is_err() {
                return;
            }
        }
        return;
    }
    let mut o = Opts {
        link: Link::Stdio,
        sd_dir: None,
        record: false,
        transmit: false,
        orientation: false,
        duration: None,
        fast: false,
        samples_csv: None,
        blocks_per_file: 13_333,
        seed: 1,
        device_id: "HM-SIM".into(),
        tilt: device::dsp::Tilt::Euler,
    };
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--pty" => o.link = Link::Pty,
            "--stdio" => o.link = Link::Stdio,
            "--no-link" => o.link = Link::None,
            "--sd-dir" => o.sd_dir = Some(it.next().unwrap_or_else(|| die(USAGE)).into()),
            "--record" => o.record = true,
            "--transmit" => o.transmit = true,
            "--orientation" => o.orientation = true,
            "--duration" => o.duration = Some(parse(it.next(), "--duration")),
            "--fast" => o.fast = true,
            "--samples-csv" => o.samples_csv = Some(it.next().unwrap_or_else(|| die(USAGE)).into()),
            "--blocks-per-file" => o.blocks_per_file = parse(it.next(), "--blocks-per-file"),
            "--seed" => o.seed = parse(it.next(), "--seed"),
            "--device-id" => o.device_id = it.next().unwrap_or_else(|| die(USAGE)),
            "--tilt" => {
                o.tilt = match it.next().as_deref() {
                    Some("euler") => device::dsp::Tilt::Euler,
                    Some("thesis") => device::dsp::Tilt::Thesis,
                    _ => die(&format!("--tilt needs euler or thesis\n{USAGE}")),
                }
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                return;
            }
            other => die(&format!("unknown option {other}\n{USAGE}")),
        }
    }
    if let Some(d) = &o.sd_dir {
        std::fs::create_dir_all(d)
            .unwrap_or_else(|e| die(&format!("cannot create {}: {e}", d.display())));
    }

    let desc = Descriptor {
        device_id: protocol::descriptor::ascii16(&o.device_id),
        ..Descriptor::thesis_default()
    };
    let mut cfg = Config::new(desc);
    cfg.has_storage = o.sd_dir.is_some();
    cfg.tilt = o.tilt;
    cfg.blocks_per_file = o.blocks_per_file;
    cfg.session_seed ^= o.seed;
    let mut dev: Box<Device<16384, 64>> = Box::new(Device::new(cfg));
    let synth = Synth::new(&desc, o.seed);
    let mut card = o.sd_dir.clone().map(|dir| Card {
        dir,
        file: None,
        files: 0,
    });
    let mut csv = o.samples_csv.as_ref().map(|p| {
        let mut w = BufWriter::new(
            File::create(p).unwrap_or_else(|e| die(&format!("cannot create {}: {e}", p.display()))),
        );
        writeln!(w, "sample_index,ax,ay,az,gx,gy,gz,mx,my,mz").unwrap();
        w
    });

    // power-on settings: local commands (no answer on the link)
    let local = |dev: &mut Device<16384, 64>, t: u8, p: &[u8]| dev.local_command(t, p);
    if o.orientation {
        local(&mut dev, 0x04, &[1]);
    }
    if o.record {
        local(&mut dev, 0x01, &[]);
    }
    if o.transmit {
        local(&mut dev, 0x03, &[]);
    }

    // the link
    let (rx_chan, mut out): (Option<mpsc::Receiver<Vec<u8>>>, Box<dyn Write>) = match o.link {
        Link::Stdio => {
            let (txc, rxc) = mpsc::channel();
            std::thread::spawn(move || {
                let mut buf = [0u8; 512];
                let mut stdin = io::stdin();
                while let Ok(n) = stdin.read(&mut buf) {
                    if n == 0 || txc.send(buf[..n].to_vec()).is_err() {
                        break;
                    }
                }
            });
            (Some(rxc), Box::new(io::stdout()))
        }
        Link::Pty => {
            let (m, _slave, path) = open_pty();
            println!("PTY {path}");
            io::stdout().flush().unwrap();
            let (txc, rxc) = mpsc::channel();
            let mfd = unsafe { libc::dup(m) };
            std::thread::spawn(move || {
                let mut buf = [0u8; 512];
                loop {
                    let n = unsafe {
                        libc::read(mfd, buf.as_mut_ptr() as *mut libc::c_void, buf.len())
                    };
                    if n > 0 {
                        if txc.send(buf[..n as usize].to_vec()).is_err() {
                            break;
                        }
                    } else {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
            });
            (Some(rxc), Box::new(unsafe { File::from_raw_fd(m) }))
        }
        Link::None => (None, Box::new(io::sink())),
    };

    let period = Duration::from_micros(device::SAMPLE_PERIOD_US as u64);
    let total = o.duration.map(|s| (s * 100.0).round() as u64);
    let start = Instant::now();
    let mut n: u64 = 0;
    let mut txbuf = vec![0u8; 16384];
    loop {
        if let Some(t) = total {
            if n >= t {
                break;
            }
        }
        if !o.fast {
            let due = start + period * n as u32;
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        // wireless receive
        if let Some(rx) = &rx_chan {
            while let Ok(bytes) = rx.try_recv() {
                dev.on_rx(&bytes);
            }
        }
        // data process
        let i = dev.sample_index();
        let raw = synth.sample(i);
        let recording = matches!(dev.record, RecordState::Opening | RecordState::Recording);
        let ev = dev.on_sample(Some(raw));
        if recording {
            if let Some(w) = csv.as_mut() {
                writeln!(
                    w,
                    "{i},{},{},{},{},{},{},{},{},{}",
                    raw[0], raw[1], raw[2], raw[3], raw[4], raw[5], raw[6], raw[7], raw[8]
                )
                .unwrap();
            }
        }
        // wireless transmit
        if ev.tx_ready {
            dev.transmit();
        }
        flush_link(&mut dev, &mut out, &mut txbuf);
        // storage task
        drain_card(&mut dev, card.as_mut());
        n += 1;
    }
    // end of the run: send what is left, stop recording (closes the file)
    flush_link(&mut dev, &mut out, &mut txbuf);
    local(&mut dev, 0x00, &[]);
    drain_card(&mut dev, card.as_mut());
    if let Some(mut w) = csv {
        w.flush().unwrap();
    }
    let c = dev.counters;
    eprintln!(
        "host-sim: {} samples, {} frames sent, {} commands, {} SD blocks in {} files, {} dropped, rx crc errors {}",
        n,
        c.frames_sent,
        c.commands,
        c.sd_blocks_written,
        card.as_ref().map_or(0, |c| c.files),
        c.dropped_samples,
        dev.rx_stats().crc_errors
    );
}

fn flush_link<const A: usize, const B: usize>(
    dev: &mut Device<A, B>,
    out: &mut Box<dyn Write>,
    buf: &mut [u8],
) {
    let k = dev.tx_take(buf);
    if k > 0 {
        // a link nobody listens to loses the bytes, as a radio would
        let _ = out.write_all(&buf[..k]);
        let _ = out.flush();
    }
}

fn drain_card<const A: usize, const B: usize>(dev: &mut Device<A, B>, card: Option<&mut Card>) {
    if let Some(card) = card {
        while let Some(op) = dev.sd_pop() {
            let is_block = matches!(op, SdOp::Block(_));
            let ok = card.apply(op);
            dev.sd_result(is_block, ok);
        }
    }
}
