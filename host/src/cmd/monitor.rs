//! `otosense monitor`: read the device's stream, show it, record it, and
//! keep going through unplugs, garbage and Ctrl-C. Everything that can be
//! is in [`crate::link`], [`crate::screen`] and [`crate::record`]; this is the loop that ties the port, the
//! terminal, the files and the clock together.

use std::{
    io::{ErrorKind, IsTerminal, Read, Write},
    path::PathBuf,
    sync::{
        OnceLock,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant, SystemTime, UNIX_EPOCH},
};

use protocol::{DeviceMessage, HostMessage};
use ratatui::{
    DefaultTerminal,
    crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers},
};
use serialport::SerialPort;

use crate::{
    cmd::upload,
    error::{Error, Result},
    link::{
        Session,
        port::{self as link, Target},
        state::Connection,
    },
    record::{
        csv_log::CsvLog,
        mcap_log::{McapEncoding, McapLog},
    },
    screen::{
        dashboard::{self, View},
        display::{printable, tell},
        headless,
    },
};

/// How often a lost port is looked for again.
const RETRY_EVERY: Duration = Duration::from_millis(500);
/// How often the device is asked again for its `Hello` until it answers.
const HELLO_EVERY: Duration = Duration::from_secs(1);
/// Dashboard redraws at most this often (about 25 per second).
const REDRAW_EVERY: Duration = Duration::from_millis(40);
/// Status lines, and MCAP chunks closed, this often.
const TICK_EVERY: Duration = Duration::from_secs(1);
/// Pause between polls while there is no port to read.
const IDLE: Duration = Duration::from_millis(20);
/// An upload not acknowledged within this is sent again.
const UPLOAD_AGAIN_AFTER: Duration = Duration::from_secs(3);

/// `monitor`'s flags.
#[derive(Debug, Clone)]
pub struct Options {
    /// The port; the Teensy (by USB ids) when `None`.
    pub port: Option<String>,
    /// The estimates log (CSV).
    pub log: Option<PathBuf>,
    /// The MCAP recording.
    pub mcap: Option<PathBuf>,
    /// What its messages are.
    pub mcap_encoding: McapEncoding,
    /// Status lines instead of the dashboard.
    pub headless: bool,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Baud rate (USB CDC and ptys ignore it).
    pub baud: u32,
    /// A calibration to upload on every connect and device restart.
    pub upload: Option<PathBuf>,
}

/// Runs `monitor` until Ctrl-C, `q`, or the end of `--duration`.
pub fn run(options: &Options) -> Result<()> {
    let started = Instant::now();
    let stop = stop_flag()?;
    stop.store(false, Ordering::SeqCst);
    let target = Target::new(options.port.as_deref());
    let path = target.resolve()?;
    let port = link::open(&path, options.baud)?;
    let upload = options.upload.as_deref().map(Upload::read).transpose()?;
    // Only now, so that a device not there leaves earlier recordings alone.
    let mut recorder = Recorder::open(options)?;
    let mut session = Session::new();
    session.state.expected_calibration = upload.as_ref().map(|u| u.id);
    let mut monitor = Monitor {
        session,
        upload,
        target,
        baud: options.baud,
        port: None,
        reopen: !link::is_pseudo_terminal(&path),
        path: path.clone(),
        hello_asked: None,
        last_attempt: started,
        started,
    };
    let mut screen = Screen::new(options.headless, recorder.names.clone());
    monitor.connected(port, &mut screen);
    let deadline = options.duration.map(|d| started + d);
    let result = monitor.run(&mut recorder, &mut screen, stop, deadline);
    screen.restore();
    let finished = recorder.finish();
    tell(&format!(
        "monitor: {}",
        monitor
            .session
            .state
            .summary(started.elapsed().as_secs_f64())
    ));
    result.and(finished)
}

/// Ctrl-C (and SIGTERM) raise this flag; the loop then ends cleanly.
fn stop_flag() -> Result<&'static AtomicBool> {
    static STOP: AtomicBool = AtomicBool::new(false);
    static INSTALLED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    INSTALLED
        .get_or_init(|| {
            ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst)).map_err(|e| e.to_string())
        })
        .clone()
        .map_err(|e| Error::Device(format!("cannot catch Ctrl-C: {e}")))?;
    Ok(&STOP)
}

/// The files being written.
struct Recorder {
    csv: Option<CsvLog>,
    mcap: Option<McapLog>,
    /// The files' names, for the dashboard.
    names: Vec<String>,
}

impl Recorder {
    fn open(options: &Options) -> Result<Self> {
        let csv = options.log.as_deref().map(CsvLog::create).transpose()?;
        let mcap = options
            .mcap
            .as_deref()
            .map(|path| McapLog::create(path, options.mcap_encoding))
            .transpose()?;
        let names = [&options.log, &options.mcap]
            .into_iter()
            .flatten()
            .map(|p| p.display().to_string())
            .collect();
        Ok(Self { csv, mcap, names })
    }

    fn record(&mut self, message: &DeviceMessage, received_ns: u64) -> Result<()> {
        if let Some(csv) = &mut self.csv {
            match message {
                DeviceMessage::Hello(hello) => csv.set_actuators(usize::from(hello.n_actuators))?,
                DeviceMessage::Estimate(frame) => csv.write(frame)?,
                _ => {}
            }
        }
        match &mut self.mcap {
            Some(mcap) => mcap.write(message, received_ns),
            None => Ok(()),
        }
    }

    /// After each read: the CSV is complete up to the last frame received.
    fn flush_csv(&mut self) -> Result<()> {
        self.csv.as_mut().map_or(Ok(()), CsvLog::flush)
    }

    fn flush_mcap(&mut self) -> Result<()> {
        self.mcap.as_mut().map_or(Ok(()), McapLog::flush)
    }

    fn finish(self) -> Result<()> {
        let csv = self.csv.map_or(Ok(()), |mut c| c.flush());
        let mcap = self.mcap.map_or(Ok(()), McapLog::finish);
        csv.and(mcap)
    }
}

/// The dashboard, or status lines.
enum Screen {
    Dashboard {
        terminal: DefaultTerminal,
        drawn: Option<Instant>,
        files: Vec<String>,
        notice: String,
    },
    Headless {
        next_line: Option<Instant>,
    },
}

impl Screen {
    /// The dashboard if asked for and stdout is a terminal; else status lines.
    fn new(headless: bool, files: Vec<String>) -> Self {
        if !headless && std::io::stdout().is_terminal() {
            match ratatui::try_init() {
                Ok(terminal) => {
                    return Self::Dashboard {
                        terminal,
                        drawn: None,
                        files,
                        notice: String::new(),
                    };
                }
                Err(e) => {
                    ratatui::restore();
                    tell(&format!(
                        "monitor: no dashboard ({e}); printing status lines"
                    ));
                }
            }
        }
        Self::Headless { next_line: None }
    }

    /// Something happened that the user should know.
    fn notice(&mut self, text: String) {
        match self {
            Self::Dashboard { notice, .. } => *notice = text,
            Self::Headless { .. } => tell(&format!("monitor: {text}")),
        }
    }

    /// Shows the state if it is time to; returns whether the user asked to quit.
    fn tick(&mut self, session: &Session, started: Instant, wait: Duration) -> bool {
        let now = Instant::now();
        match self {
            Self::Dashboard {
                terminal,
                drawn,
                files,
                notice,
            } => {
                let mut quit = false;
                while event::poll(wait).unwrap_or(false) {
                    if let Ok(Event::Key(key)) = event::read()
                        && key.kind == KeyEventKind::Press
                    {
                        let ctrl_c = key.code == KeyCode::Char('c')
                            && key.modifiers.contains(KeyModifiers::CONTROL);
                        quit |= ctrl_c || matches!(key.code, KeyCode::Char('q') | KeyCode::Esc);
                    }
                    if quit {
                        break;
                    }
                }
                if drawn.is_none_or(|t| now.duration_since(t) >= REDRAW_EVERY) {
                    *drawn = Some(now);
                    let view = View {
                        now,
                        elapsed: now.duration_since(started),
                        recording: files,
                        notice,
                    };
                    // A failed draw (terminal gone) must not stop the recording.
                    let _ = terminal.draw(|f| dashboard::render(f, &session.state, &view));
                }
                quit
            }
            Self::Headless { next_line } => {
                std::thread::sleep(wait);
                let due = next_line.get_or_insert(started + TICK_EVERY);
                if now >= *due {
                    while *due <= now {
                        *due += TICK_EVERY;
                    }
                    let line =
                        headless::status_line(&session.state, now, now.duration_since(started));
                    // A closed pipe (`| head`) must not stop the recording.
                    let _ = writeln!(std::io::stdout(), "{line}");
                }
                false
            }
        }
    }

    fn restore(&mut self) {
        if let Self::Dashboard { .. } = self {
            ratatui::restore();
        }
    }
}

/// The calibration `monitor --calibration` keeps in use on the device.
struct Upload {
    id: u32,
    messages: Vec<HostMessage>,
    /// When it was last sent, until the device acknowledges it.
    sent: Option<Instant>,
}

impl Upload {
    fn read(path: &std::path::Path) -> Result<Self> {
        let (blob, id) = upload::blob(path)?;
        let messages = protocol::upload_messages(&blob)
            .map_err(|e| Error::input(path, None, None, format!("cannot upload: {e:?}")))?
            .collect();
        Ok(Self {
            id,
            messages,
            sent: None,
        })
    }
}

/// The link and what is known about it.
struct Monitor {
    session: Session,
    upload: Option<Upload>,
    target: Target,
    baud: u32,
    port: Option<Box<dyn SerialPort>>,
    path: String,
    /// Whether a lost port is looked for again: not a pseudo-terminal's
    /// (see [`link::is_pseudo_terminal`]); the run ends with it.
    reopen: bool,
    /// When `Hello` was last asked for, until the device answers.
    hello_asked: Option<Instant>,
    last_attempt: Instant,
    started: Instant,
}

impl Monitor {
    fn run(
        &mut self,
        recorder: &mut Recorder,
        screen: &mut Screen,
        stop: &AtomicBool,
        deadline: Option<Instant>,
    ) -> Result<()> {
        let mut buf = [0u8; 4096];
        let mut next_tick = self.started + TICK_EVERY;
        loop {
            if stop.load(Ordering::SeqCst) || deadline.is_some_and(|d| Instant::now() >= d) {
                return Ok(());
            }
            let mut wait = Duration::ZERO;
            match self.port.as_mut().map(|p| p.read(&mut buf)) {
                Some(Ok(0)) => self.disconnected("end of stream".to_string(), screen),
                Some(Ok(n)) => self.received(&buf[..n], recorder, screen)?,
                Some(Err(e)) if is_quiet(&e) => {}
                Some(Err(e)) => self.disconnected(e.to_string(), screen),
                None if !self.reopen => return Ok(()),
                None => {
                    wait = IDLE;
                    self.reconnect(screen);
                }
            }
            self.ask_hello(screen);
            self.retry_upload(screen);
            if screen.tick(&self.session, self.started, wait) {
                return Ok(());
            }
            let now = Instant::now();
            if now >= next_tick {
                next_tick = now + TICK_EVERY;
                recorder.flush_mcap()?;
            }
        }
    }

    fn received(
        &mut self,
        bytes: &[u8],
        recorder: &mut Recorder,
        screen: &mut Screen,
    ) -> Result<()> {
        let received_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
        for message in self.session.push(bytes, Instant::now()) {
            recorder.record(&message, received_ns)?;
            match &message {
                DeviceMessage::Hello(hello) => {
                    link::check_version(hello.protocol_version)?;
                    if self.hello_asked.take().is_some() {
                        screen.notice(format!(
                            "{}: firmware {}, calibration {:08x}, {} actuators",
                            self.path,
                            printable(&hello.firmware_version),
                            hello.calibration_id,
                            hello.n_actuators
                        ));
                    }
                }
                DeviceMessage::State(state) => {
                    if let Some((before, after)) = self.session.state.calibration_changed
                        && state.calibration_id == after
                    {
                        screen.notice(format!(
                            "WARNING: the calibration in use changed from {before:08x} to {after:08x}"
                        ));
                    }
                    self.keep_calibration(state.calibration_id, screen);
                }
                DeviceMessage::CalibrationAck { id } => {
                    if let Some(upload) = self.upload.as_mut().filter(|u| u.id == *id) {
                        upload.sent = None;
                        screen.notice(format!("calibration {id:08x} uploaded and in use"));
                    }
                }
                DeviceMessage::CalibrationRefused { reason } => {
                    if let Some(upload) = &mut self.upload {
                        upload.sent = None;
                        screen.notice(format!(
                            "the device refused calibration {:08x}: {}",
                            upload.id,
                            upload::refused(reason)
                        ));
                    }
                }
                DeviceMessage::Log { level, text, .. } => {
                    if let Screen::Headless { .. } = screen {
                        let level = format!("{level:?}").to_lowercase();
                        tell(&format!("device {level}: {}", printable(text)));
                    }
                }
                _ => {}
            }
        }
        if self.session.state.take_restart() {
            // A restarted device does not stream until asked again.
            screen.notice(format!("{}: the device restarted", self.path));
            self.greet(screen);
        }
        recorder.flush_csv()
    }

    fn connected(&mut self, port: Box<dyn SerialPort>, screen: &mut Screen) {
        let state = &mut self.session.state;
        if state.connection.is_some() {
            state.reconnects += 1;
            screen.notice(format!("reconnected to {}", self.path));
        } else {
            screen.notice(format!("connected to {}", self.path));
        }
        state.connection = Some(Connection::Connected(self.path.clone()));
        self.port = Some(port);
        self.greet(screen);
    }

    /// Asks for the device's `Hello` and its stream. A port that will not
    /// take the bytes just now is asked again with the next hello.
    fn greet(&mut self, screen: &mut Screen) {
        let Some(port) = self.port.as_mut() else {
            return;
        };
        match link::send(port, &[HostMessage::Hello, HostMessage::StartStream]) {
            Err(e) if !is_quiet(&e) => self.disconnected(format!("cannot write: {e}"), screen),
            _ => self.hello_asked = Some(Instant::now()),
        }
    }

    /// With `--calibration`: sends it whenever the device runs another
    /// (after connecting, after a restart lost it), and again if an
    /// upload goes unanswered.
    fn keep_calibration(&mut self, in_use: u32, screen: &mut Screen) {
        let Some(upload) = self.upload.as_mut() else {
            return;
        };
        if in_use == upload.id {
            upload.sent = None;
            return;
        }
        if upload
            .sent
            .is_some_and(|t| t.elapsed() < UPLOAD_AGAIN_AFTER)
        {
            return;
        }
        let Some(port) = self.port.as_mut() else {
            return;
        };
        upload.sent = Some(Instant::now());
        match link::send(port, &upload.messages) {
            Err(e) if !is_quiet(&e) => self.disconnected(format!("cannot write: {e}"), screen),
            _ => screen.notice(format!(
                "calibration {in_use:08x} in use: uploading {:08x}",
                upload.id
            )),
        }
    }

    /// An upload the device has not answered is sent again.
    fn retry_upload(&mut self, screen: &mut Screen) {
        let unanswered = self
            .upload
            .as_ref()
            .and_then(|u| u.sent)
            .is_some_and(|t| t.elapsed() >= UPLOAD_AGAIN_AFTER);
        let in_use = self.session.state.device_state.map(|s| s.calibration_id);
        if let (true, Some(in_use)) = (unanswered, in_use) {
            self.keep_calibration(in_use, screen);
        }
    }

    fn disconnected(&mut self, why: String, screen: &mut Screen) {
        if self.port.take().is_none() {
            return;
        }
        self.session.cut(Instant::now());
        self.session.state.connection = Some(Connection::Disconnected(self.path.clone()));
        self.last_attempt = Instant::now();
        let next = if self.reopen {
            format!("retrying every {} s", RETRY_EVERY.as_secs_f64())
        } else {
            "a pseudo-terminal is not reopened; stopping".to_string()
        };
        screen.notice(format!("disconnected from {} ({why}); {next}", self.path));
    }

    fn reconnect(&mut self, screen: &mut Screen) {
        let now = Instant::now();
        if now.duration_since(self.last_attempt) < RETRY_EVERY {
            return;
        }
        self.last_attempt = now;
        let Ok(path) = self.target.resolve() else {
            return;
        };
        if let Ok(port) = link::open(&path, self.baud) {
            self.path = path;
            self.connected(port, screen);
        }
    }

    /// Asks again for a `Hello` the device has not sent (lost, or sent
    /// before the port was open).
    fn ask_hello(&mut self, screen: &mut Screen) {
        if self
            .hello_asked
            .is_some_and(|asked| asked.elapsed() >= HELLO_EVERY)
        {
            self.greet(screen);
        }
    }
}

/// Port errors that only mean "not now".
fn is_quiet(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
    )
}
