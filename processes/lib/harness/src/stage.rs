//! The life cycle every CinePilot process goes through, written once. A process is a [`Stage`]
//! (copper-rs's task life cycle is the model): [`Stage::new`] builds it from its typed params and
//! opens the ports its configuration declares, [`Stage::start`] runs once real-time settings are
//! in effect, [`Stage::process`] handles each wake-up of the loop, [`Stage::stop`] runs on
//! shutdown. [`run`] owns the rest: arguments, configuration, logging, the bus, the params, RT
//! set-up, the WaitSet loop with deadlines and stats, SIGTERM and the exit codes, so a process's
//! `main.rs` is one call and its stage.

use crate::any::AnySubscriber;
use crate::bus::{
    Bus, BusError, FrameSubscriber, Publisher, SlicePublisher, SliceSubscriber, Subscriber,
    Waitable,
};
use crate::counters::{Counter, Counters, Field, Mirror};
use crate::latency::Recorder;
use crate::process::{ProcessContext, EXIT_RT_REFUSED, EXIT_RUNTIME};
use crate::run::{Control, Exit, LoopInput, Wake};
use rt_config::{ConfigError, ParamError, Params, SystemConfig, EXIT_CONFIG};
use shared_types::{monotonic_ns, Message, SliceHeader};
use std::ops::Deref;
use std::rc::Rc;
use std::time::Duration;

/// What woke the stage, by topic name (the stage compares it with its ports' [`Port::topic`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// The input of this topic has new data: take it from the port.
    Data(&'static str),
    /// The input of this topic got nothing within its deadline (once per deadline period while
    /// the silence lasts): information for the stage, not an error.
    Missed(&'static str),
    /// The stage's interval elapsed.
    Tick,
}

/// When the loop wakes a stage besides its inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Schedule {
    /// Only data and deadlines wake it (`rate_hz` is not used).
    OnData,
    /// Every `1 / rate_hz`, or this period when the configuration gives no rate.
    Every(Duration),
}

/// Why a stage cannot start; [`run`] logs it and exits with the matching code.
#[derive(Debug)]
pub enum StartError {
    /// A bad value below `<process>.params`: exit 2 naming the file and the key.
    Param(ParamError),
    /// Any other configuration error, with its full message: exit 2.
    Config(String),
    /// A device, file, model or address the process cannot use: exit 2, since restarting
    /// cannot make it appear (the message says what to fix).
    Startup(String),
    /// The shared-memory bus or the loop failed: exit 1, restarted with backoff.
    Bus(String),
    /// `system.rt_required` and the OS refused a real-time setting: exit 3, not restarted.
    RealTime(String),
}

impl From<ParamError> for StartError {
    fn from(e: ParamError) -> Self {
        Self::Param(e)
    }
}

impl From<ConfigError> for StartError {
    fn from(e: ConfigError) -> Self {
        Self::Config(e.to_string())
    }
}

impl From<BusError> for StartError {
    fn from(e: BusError) -> Self {
        Self::Bus(e.to_string())
    }
}

impl StartError {
    /// A start-up failure other than configuration (a file, a device, a link).
    pub fn startup(e: impl std::fmt::Display) -> Self {
        Self::Startup(e.to_string())
    }
}

/// An input port the stage keeps; the loop waits on the same port.
pub struct Port<S>(Rc<S>);

/// A typed input.
pub type Input<T> = Port<Subscriber<T>>;

impl<S: Waitable> Port<S> {
    /// Whether `event` is new data on this port.
    pub fn has_data(&self, event: Event) -> bool {
        event == Event::Data(self.0.topic())
    }

    /// Whether `event` is a missed deadline of this port.
    pub fn missed(&self, event: Event) -> bool {
        event == Event::Missed(self.0.topic())
    }

    pub fn topic(&self) -> &'static str {
        self.0.topic()
    }
}

/// Another handle on the same port (a reference count, no allocation), so a stage can take
/// messages while it mutates itself.
impl<S> Clone for Port<S> {
    fn clone(&self) -> Self {
        Self(Rc::clone(&self.0))
    }
}

impl<S> Deref for Port<S> {
    type Target = S;
    fn deref(&self) -> &S {
        &self.0
    }
}

/// What [`Stage::new`] gets besides its params: the configuration and the ports it declares.
pub struct Setup<'a> {
    ctx: &'a ProcessContext,
    inputs: Vec<(Rc<dyn Waitable>, Option<Duration>)>,
    counters: Counters,
}

impl<'a> Setup<'a> {
    pub fn name(&self) -> &'static str {
        self.ctx.name
    }

    /// The counter `name` of this stage, which the loop publishes on `stats` and logs every
    /// [`crate::counters::LOG_PERIOD`] when it changed (see [`crate::counters`]).
    pub fn counter(&mut self, name: &str) -> Counter {
        self.counters.register(name)
    }

    /// Counters mirroring the fields of a library's counters struct (see [`Mirror`]).
    pub fn mirror<T>(&mut self, fields: &'static [Field<T>]) -> Mirror<T> {
        Mirror::new(&mut self.counters, fields)
    }

    /// The whole system configuration (the origin, the file's path for relative paths).
    pub fn config(&self) -> &'a SystemConfig {
        &self.ctx.config
    }

    /// The input `T`, with the queue and deadline of this process's `inputs.<topic>`; refused
    /// when the configuration does not declare it.
    pub fn subscribe<T: Message>(&mut self) -> Result<Input<T>, StartError> {
        let topic = T::TOPIC.name;
        let queue = self.declared_input(topic)?;
        let port = Rc::new(self.ctx.bus.subscriber::<T>(queue)?);
        Ok(self.attach(topic, port))
    }

    /// The input `T` when the configuration declares it, else `None` (for inputs a stage can
    /// do without, such as the shot).
    pub fn subscribe_optional<T: Message>(&mut self) -> Result<Option<Input<T>>, StartError> {
        if self.ctx.common().inputs.contains_key(T::TOPIC.name) {
            self.subscribe().map(Some)
        } else {
            Ok(None)
        }
    }

    /// The `frames` input (zero-copy image samples), declared like any other.
    pub fn subscribe_frames(&mut self) -> Result<Port<FrameSubscriber>, StartError> {
        self.subscribe_slices()
    }

    /// A zero-copy slice input behind header `H` (`frames`, `depth_frames`), declared like any
    /// other.
    pub fn subscribe_slices<H: SliceHeader>(
        &mut self,
    ) -> Result<Port<SliceSubscriber<H>>, StartError> {
        let topic = H::TOPIC.name;
        let queue = self.declared_input(topic)?;
        let port = Rc::new(self.ctx.bus.slice_subscriber::<H>(queue)?);
        Ok(self.attach(topic, port))
    }

    /// [`Setup::subscribe_slices`] when the configuration declares the input, else `None`.
    pub fn subscribe_slices_optional<H: SliceHeader>(
        &mut self,
    ) -> Result<Option<Port<SliceSubscriber<H>>>, StartError> {
        if self.ctx.common().inputs.contains_key(H::TOPIC.name) {
            self.subscribe_slices().map(Some)
        } else {
            Ok(None)
        }
    }

    /// An input chosen by name at run time (the probe reads whatever it is told to).
    pub fn subscribe_any(&mut self, topic: &str) -> Result<Port<AnySubscriber>, StartError> {
        let queue = self.declared_input(topic)?;
        let port = Rc::new(AnySubscriber::open(&self.ctx.bus, topic, queue)?);
        Ok(self.attach(topic, port))
    }

    /// The output `T`; refused when this process's `outputs` does not list it.
    pub fn publish<T: Message>(&self) -> Result<Publisher<T>, StartError> {
        self.declared_output(T::TOPIC.name)?;
        Ok(self.ctx.bus.publisher::<T>()?)
    }

    /// The output `T` when the configuration lists it, else `None` (for outputs a stage can
    /// do without, such as the gimbal's attitude).
    pub fn publish_optional<T: Message>(&self) -> Result<Option<Publisher<T>>, StartError> {
        match self.ctx.common().outputs.iter().any(|o| o == T::TOPIC.name) {
            true => self.publish().map(Some),
            false => Ok(None),
        }
    }

    /// A zero-copy slice output behind header `H` (`frames`, `depth_frames`), each slice up to
    /// `max_bytes`; refused when `outputs` does not list the topic.
    pub fn publish_slices<H: SliceHeader>(
        &self,
        max_bytes: usize,
    ) -> Result<SlicePublisher<H>, StartError> {
        self.declared_output(H::TOPIC.name)?;
        Ok(self.ctx.bus.slice_publisher::<H>(max_bytes)?)
    }

    /// The bus, for a codec that opens its own port for output `topic` (the frame writer);
    /// refused like [`Setup::publish`] when `outputs` does not list the topic.
    pub fn bus_for_output(&self, topic: &str) -> Result<&'a Bus, StartError> {
        self.declared_output(topic)?;
        Ok(&self.ctx.bus)
    }

    /// The input `T`, declared like [`Setup::subscribe`], that the stage reads when it wants to
    /// (the sim view takes the latest truth per frame): it does not wake the loop and has no
    /// deadline.
    pub fn subscribe_polled<T: Message>(&mut self) -> Result<Subscriber<T>, StartError> {
        let queue = self.declared_input(T::TOPIC.name)?;
        Ok(self.ctx.bus.subscriber::<T>(queue)?)
    }

    fn attach<S: Waitable + 'static>(&mut self, topic: &str, port: Rc<S>) -> Port<S> {
        let deadline = self
            .ctx
            .common()
            .inputs
            .get(topic)
            .and_then(|i| i.deadline_ms)
            .map(|ms| Duration::from_secs_f64(ms / 1000.0));
        self.inputs.push((port.clone(), deadline));
        Port(port)
    }

    fn declared_input(&self, topic: &str) -> Result<usize, StartError> {
        match self.ctx.common().inputs.get(topic) {
            Some(input) => Ok(input.queue),
            None => Err(self.undeclared(
                format!("{}.inputs.{topic}", self.ctx.name),
                format!(
                    "{} reads '{topic}' but the config does not declare inputs.{topic}",
                    self.ctx.name
                ),
            )),
        }
    }

    fn declared_output(&self, topic: &str) -> Result<(), StartError> {
        if self.ctx.common().outputs.iter().any(|o| o == topic) {
            return Ok(());
        }
        Err(self.undeclared(
            format!("{}.outputs", self.ctx.name),
            format!(
                "{} publishes '{topic}' but the config does not list it in outputs",
                self.ctx.name
            ),
        ))
    }

    fn undeclared(&self, key: String, message: String) -> StartError {
        ConfigError {
            file: self.ctx.config.source.clone(),
            key: Some(key),
            line: None,
            message,
        }
        .into()
    }
}

/// What one wake-up gives the stage besides the event: the time it woke and the recorder (to
/// add latency series of its own, such as the planner's `plan`).
pub struct Cycle<'r> {
    /// [ns] monotonic time of the wake-up.
    pub now_ns: u64,
    pub recorder: &'r mut Recorder,
}

/// One process's behaviour; [`run`] drives it.
pub trait Stage: Sized {
    /// The process's own settings (`[<process>.params]`).
    type Params: Params;
    /// Whether the loop ticks, and at which default period.
    const SCHEDULE: Schedule;

    /// Builds the stage and opens its ports (`ctx.subscribe`, `ctx.publish`).
    fn new(params: Self::Params, ctx: &mut Setup<'_>) -> Result<Self, StartError>;

    /// Runs once after the real-time settings are applied, before the first wake-up.
    fn start(&mut self) -> Result<(), StartError> {
        Ok(())
    }

    /// Handles one wake-up; its time is the cycle time (except for missed deadlines).
    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control;

    /// Runs once when the loop ends, saying why (SIGTERM/SIGINT or [`Control::Stop`]).
    fn stop(&mut self, _exit: Exit) {}
}

/// Runs process `name` as stage `S` until SIGTERM/SIGINT or until the stage stops. A start-up
/// failure exits with its code (see [`crate::process`]): 2 for a configuration, file, device or
/// model the process cannot use, 3 when a required real-time setting is refused, 1 when the bus
/// failed. Every port and the node are closed before the process exits, so a process that
/// cannot start leaves nothing behind in shared memory.
pub fn run<S: Stage>(name: &'static str) {
    let ctx = ProcessContext::init(name);
    let failed = drive::<S>(&ctx).err();
    crate::notify::stopping();
    let code = failed.map(|e| {
        let (message, code) = match e {
            StartError::Param(e) => (ctx.config.param_error(ctx.name, e).to_string(), EXIT_CONFIG),
            StartError::Config(m) | StartError::Startup(m) => (m, EXIT_CONFIG),
            StartError::RealTime(m) => (m, EXIT_RT_REFUSED),
            StartError::Bus(m) => (m, EXIT_RUNTIME),
        };
        tracing::error!("{message}");
        // One line a person sees even with logging filtered or redirected.
        eprintln!("cinepilot-{name}: {message}");
        code
    });
    // The node and its files go before the exit, which would skip their destructors; the
    // last process of a domain to end takes the domain's remaining files with it.
    let domain = ctx.config.system.domain.clone();
    drop(ctx);
    let cleaned = crate::clean::clean_domain(&domain);
    tracing::debug!(%cleaned, "shared memory at exit");
    if let Some(code) = code {
        std::process::exit(code)
    }
}

/// Builds, starts and runs the stage; every port it opened is closed when this returns.
fn drive<S: Stage>(ctx: &ProcessContext) -> Result<(), StartError> {
    let name = ctx.name;
    let params: S::Params = ctx.config.checked_params(name)?;
    let mut setup = Setup {
        ctx,
        inputs: Vec::new(),
        counters: Counters::default(),
    };
    let mut stage = S::new(params, &mut setup)?;
    let ports = setup.inputs;
    ctx.apply_rt().map_err(StartError::RealTime)?;
    stage.start()?;
    let inputs: Vec<LoopInput<'_>> = ports
        .iter()
        .map(|(port, deadline)| LoopInput {
            source: &**port,
            deadline: *deadline,
        })
        .collect();
    let interval = match S::SCHEDULE {
        Schedule::OnData => None,
        Schedule::Every(default) => Some(ctx.interval().unwrap_or(default)),
    };
    let mut lp = ctx.new_loop()?;
    lp.recorder.counters = setup.counters;
    crate::notify::ready();
    let exit = lp.run(&inputs, interval, |wake, recorder| {
        let event = match wake {
            Wake::Data(i) => Event::Data(inputs[i].source.topic()),
            Wake::Missed(i) => Event::Missed(inputs[i].source.topic()),
            Wake::Tick => Event::Tick,
        };
        let mut cycle = Cycle {
            now_ns: monotonic_ns(),
            recorder,
        };
        stage.process(event, &mut cycle)
    })?;
    stage.stop(exit);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::process::EXIT_NO_RESTART;

    #[test]
    fn exit_codes_keep_their_values() {
        assert_eq!((EXIT_CONFIG, EXIT_RUNTIME, EXIT_RT_REFUSED), (2, 1, 3));
        assert_eq!(EXIT_NO_RESTART, [2, 3]);
    }

    /// Set by the test when it has seen the counter on `stats`.
    static SEEN: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

    /// Counts its ticks until the test has seen them on `stats`.
    struct Ticker(Counter);

    impl Stage for Ticker {
        type Params = rt_config::ProbeParams;
        const SCHEDULE: Schedule = Schedule::Every(Duration::from_millis(5));

        fn new(_: Self::Params, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
            Ok(Self(ctx.counter("ticks")))
        }

        fn process(&mut self, _: Event, _: &mut Cycle<'_>) -> Control {
            self.0.incr();
            match SEEN.load(std::sync::atomic::Ordering::Relaxed) {
                true => Control::Stop,
                false => Control::Continue,
            }
        }
    }

    #[test]
    fn a_counter_a_stage_increments_arrives_on_stats() {
        let domain = format!("cpcounters_{}", std::process::id());
        let stats_dir = tempfile::tempdir().unwrap();
        let text = rt_config::profile("sim").unwrap();
        let mut config = rt_config::load_str(text, std::path::Path::new("sim.toml")).unwrap();
        config.system.domain = domain.clone();
        config.system.stats_period_ms = 20.0;
        config.system.stats_dir = stats_dir.path().to_path_buf();
        let stage = {
            let domain = domain.clone();
            std::thread::spawn(move || {
                let bus = Bus::open(&domain, "probe").unwrap();
                let ctx = ProcessContext {
                    name: "probe",
                    config,
                    bus,
                };
                drive::<Ticker>(&ctx).map_err(|e| format!("{e:?}"))
            })
        };
        let seen = {
            let bus = Bus::open(&domain, "counterstest").unwrap();
            let stats = bus.subscriber::<shared_types::StageStats>(64).unwrap();
            let t0 = std::time::Instant::now();
            let mut seen = None;
            while seen.is_none() && t0.elapsed() < Duration::from_secs(10) {
                stats.take_each(|st| {
                    let counters = &st.counters[..st.n_counters as usize];
                    if let Some(c) = counters.iter().find(|c| c.value >= 3) {
                        seen = Some((shared_types::stats::name_str(&c.name), c.value));
                    }
                });
                std::thread::sleep(Duration::from_millis(5));
            }
            SEEN.store(true, std::sync::atomic::Ordering::Relaxed);
            seen
        };
        let ended = stage.join().unwrap();
        crate::clean::clean_domain(&domain);
        assert_eq!(ended, Ok(()));
        let (name, value) = seen.expect("no summary with the counter within 10 s");
        assert_eq!(name, "ticks");
        assert!(value >= 3, "{value}");
        assert_eq!(
            crate::clean::domain_files(&domain).0,
            0,
            "files left behind"
        );
    }
}
