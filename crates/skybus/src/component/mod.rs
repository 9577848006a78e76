//! The public service API: how any crate puts its own periodic tasks on the bus.
//!
//! A service binary hands skybus a [`Registry`] of the task kinds it provides. Each [`Kind`]
//! declares its typed ports and a constructor; the constructor gets a [`Context`] that opens
//! those ports (checked against the declaration) and reads the task's `[service.task.params]`.
//! The task itself is an [`exec::Task`](crate::exec::Task): `step` once per release.
//!
//! ```no_run
//! use skybus::component::{Context, Kind, Registry};
//! use skybus::exec::{Release, Task};
//!
//! skybus::message! {
//!     #[type_name("example.Rate.v1")]
//!     /// A rate, rad/s.
//!     pub struct Rate { pub rad_s: f64 = 10.0 }
//! }
//!
//! struct Echo { input: skybus::bus::Reader<Rate>, out: skybus::bus::Writer<Rate> }
//! impl Task for Echo {
//!     fn step(&mut self, r: &Release) { let _ = self.input.read_at(r.logical_ns); }
//! }
//! fn main() -> std::process::ExitCode {
//!     Registry::new()
//!         .kind(Kind::new("echo", |ctx: &mut Context| Ok(Echo { input: ctx.reader("in")?, out: ctx.writer("out")? }))
//!             .input::<Rate>("in")
//!             .output::<Rate>("out"))
//!         .main()
//! }
//! ```
//!
//! The binary then answers `--describe` with its manifest, and a deployment runs it with
//! `[[service]] binary = "PATH"`: `check` and `run` treat it exactly like a built-in.

use crate::bus::{Bus, Domain, RawReader, RawWriter, Reader, Writer};
use crate::config::Plan;
use crate::config::{Bundle, KindInfo, Manifest, PortInfo, TaskSpec};
use crate::exec::Task;
use crate::launch::service::ServiceBinary;
use crate::msg::{Message, MessageLayout};
use std::process::ExitCode;
use std::sync::Arc;

type Constructor = Box<dyn Fn(&mut Context) -> Result<Box<dyn Task>, String> + Send + Sync>;

/// One task kind a binary provides: its name, typed ports and constructor.
pub struct Kind {
    info: KindInfo,
    build: Constructor,
}

impl Kind {
    /// A kind named `name` (as in `kind = "…"` in a deployment) built by `build`.
    pub fn new<T, F>(name: &str, build: F) -> Self
    where
        T: Task + 'static,
        F: Fn(&mut Context) -> Result<T, String> + Send + Sync + 'static,
    {
        Self {
            info: KindInfo {
                name: name.to_string(),
                ports: Vec::new(),
                declared_ports: false,
                boundary: false,
            },
            build: Box::new(move |ctx| Ok(Box::new(build(ctx)?) as Box<dyn Task>)),
        }
    }

    /// The kind's ports are declared by each task: every wired input and output, typed by
    /// `params.ports.<port>.type` (see [`Catalog::ports_of`](crate::config::Catalog::ports_of)).
    /// Its constructor opens them with [`Context::raw_reader`] and [`Context::raw_writer`].
    pub fn declared_ports(mut self) -> Self {
        self.info.declared_ports = true;
        self
    }

    /// The kind's outputs come from outside the deployment (a gateway's device, a simulator
    /// across a socket): the recording always keeps them, and replay feeds them from it instead
    /// of running the task.
    pub fn boundary(mut self) -> Self {
        self.info.boundary = true;
        self
    }

    /// An input port reading messages of type `M`.
    pub fn input<M: Message>(self, port: &str) -> Self {
        self.port("in", port, M::layout())
    }

    /// An output port writing messages of type `M`.
    pub fn output<M: Message>(self, port: &str) -> Self {
        self.port("out", port, M::layout())
    }

    fn port(mut self, dir: &str, name: &str, layout: MessageLayout) -> Self {
        assert!(
            self.info.port(name).is_none(),
            "kind `{}` declares port `{name}` twice",
            self.info.name
        );
        self.info.ports.push(PortInfo {
            name: name.to_string(),
            dir: dir.to_string(),
            optional: false,
            stale_after_us: None,
            layout,
        });
        self
    }
}

/// The task kinds one service binary provides, and optionally the bundle it belongs to and the
/// commands it runs besides.
#[derive(Default)]
pub struct Registry {
    kinds: Vec<Kind>,
    bundle: Option<Arc<dyn Bundle>>,
    commands: Vec<(String, crate::launch::service::CommandFn)>,
}

impl Registry {
    /// An empty registry: no kinds, no bundle, no commands.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds task kind `k`. Panics if a kind of the same name is already registered.
    pub fn kind(mut self, k: Kind) -> Self {
        assert!(
            self.kinds.iter().all(|o| o.info.name != k.info.name),
            "kind `{}` registered twice",
            k.info.name
        );
        self.kinds.push(k);
        self
    }

    /// The binary belongs to `bundle`: it owns the bundle's deployment sections and scores
    /// runs for it (see [`crate::config::bundle`]).
    pub fn bundle(mut self, bundle: impl Bundle + 'static) -> Self {
        self.bundle = Some(Arc::new(bundle));
        self
    }

    /// The binary also runs command `name` (`BINARY name ARGS…`; `skybus name …` runs it when
    /// the binary is `skybus-<name>`).
    pub fn command(
        mut self,
        name: &str,
        run: impl Fn(&[String]) -> ExitCode + Send + Sync + 'static,
    ) -> Self {
        self.commands.push((name.to_string(), Box::new(run)));
        self
    }

    /// What `--describe` prints.
    pub fn manifest(&self) -> Manifest {
        let mut m = Manifest {
            kinds: self.kinds.iter().map(|k| k.info.clone()).collect(),
            bundle: None,
            messages: Vec::new(),
            commands: self.commands.iter().map(|(n, _)| n.clone()).collect(),
        };
        if let Some(b) = &self.bundle {
            m.bundle = Some(b.info());
            m.messages = b.messages();
        }
        m
    }

    /// The binary's `main`: `--describe`, the bundle's answers, hosting, its commands, or run
    /// the service the launcher names (see [`crate::launch::service`]).
    pub fn main(mut self) -> ExitCode {
        let kinds = self.kinds.iter().map(|k| k.info.clone()).collect();
        let bundle = self.bundle.take();
        let commands = std::mem::take(&mut self.commands);
        let me = Arc::new(self);
        let mut binary = ServiceBinary::new(
            kinds,
            Arc::new(move |plan, spec, domain, node| me.build(plan, spec, domain, node)),
        );
        if let Some(b) = bundle {
            binary = binary.bundle(b);
        }
        for (name, run) in commands {
            binary = binary.command(&name, run);
        }
        binary.main()
    }

    /// Builds the task `spec` of `plan` with this registry's constructor for its kind, on a bus
    /// node of its own: what the service runtime does per task, for in-process stepping and
    /// tests.
    pub fn build(
        &self,
        plan: &Plan,
        spec: &TaskSpec,
        domain: &Domain,
        node: &str,
    ) -> Result<Box<dyn Task>, String> {
        let kind = self
            .kinds
            .iter()
            .find(|k| k.info.name == spec.kind)
            .ok_or_else(|| format!("this binary has no kind `{}`", spec.kind))?;
        let bus = Bus::open(domain, node).map_err(|e| e.to_string())?;
        let ports = if kind.info.declared_ports {
            plan.catalog.ports_of(spec)?
        } else {
            kind.info.ports.clone()
        };
        let mut ctx = Context {
            plan,
            spec,
            bus,
            info: &kind.info,
            ports,
        };
        (kind.build)(&mut ctx).map_err(|e| format!("task `{}` ({}): {e}", spec.name, spec.kind))
    }
}

/// What a kind's constructor gets: its task's configuration and its ports.
pub struct Context<'a> {
    plan: &'a Plan,
    spec: &'a TaskSpec,
    bus: Bus,
    info: &'a KindInfo,
    ports: Vec<PortInfo>,
}

impl Context<'_> {
    /// The task as the deployment declares it (name, period, deadline, wiring).
    pub fn spec(&self) -> &TaskSpec {
        self.spec
    }

    /// The deployment's name (what a gateway tells other boxes it speaks for).
    pub fn deployment_name(&self) -> &str {
        &self.plan.deployment.name
    }

    /// The deployment's seed: seed every simulator from it (and the task name) for determinism.
    pub fn seed(&self) -> u64 {
        self.plan.deployment.seed
    }

    /// The task's `[service.task.params]`, deserialized (missing keys take `P`'s serde defaults).
    pub fn params<P: serde::de::DeserializeOwned>(&self) -> Result<P, String> {
        let table = self.spec.params.clone().unwrap_or_default();
        toml::Value::Table(table)
            .try_into()
            .map_err(|e| format!("params: {e}"))
    }

    /// The deployment's section `name` (`[yaw_damper]`), deserialized, if the file has it: a
    /// bundle's deployment-wide settings (its binary checked them at load with
    /// `--check-sections`).
    pub fn section<S: serde::de::DeserializeOwned>(&self, name: &str) -> Result<Option<S>, String> {
        match self.plan.deployment.sections.get(name) {
            None => Ok(None),
            Some(v) => v
                .clone()
                .try_into()
                .map(Some)
                .map_err(|e: toml::de::Error| format!("section `{name}`: {}", e.message())),
        }
    }

    /// The task's ports as wired: the kind's, or those the task declares.
    pub fn ports(&self) -> &[PortInfo] {
        &self.ports
    }

    fn declared(&self, port: &str, input: bool, type_name: &str) -> Result<&str, String> {
        let p = self
            .ports
            .iter()
            .find(|p| p.name == port)
            .filter(|p| p.is_input() == input)
            .ok_or_else(|| {
                format!(
                    "kind `{}` declares no {} port `{port}`",
                    self.info.name,
                    if input { "input" } else { "output" }
                )
            })?;
        if p.layout.type_name != type_name {
            return Err(format!(
                "port `{port}` is declared as `{}` but opened as `{type_name}`",
                p.layout.type_name
            ));
        }
        let map = if input {
            &self.spec.inputs
        } else {
            &self.spec.outputs
        };
        map.get(port)
            .map(String::as_str)
            .ok_or_else(|| format!("port `{port}` is not wired in the plan"))
    }

    /// Reader of input port `port`: LET reads, validated, stale when older than its
    /// producer's period.
    pub fn reader<M: Message>(&mut self, port: &str) -> Result<Reader<M>, String> {
        let topic = self.declared(port, true, M::TYPE_NAME)?.to_string();
        open_reader(self.plan, self.spec, &self.bus, &topic)
    }

    /// Queuing reader of input port `port`: [`Reader::drain_at`] hands out every sample once.
    pub fn queue<M: Message>(&mut self, port: &str) -> Result<Reader<M>, String> {
        let topic = self.declared(port, true, M::TYPE_NAME)?.to_string();
        open_queue(self.plan, self.spec, &self.bus, &topic)
    }

    /// The single writer of output port `port`.
    pub fn writer<M: Message>(&mut self, port: &str) -> Result<Writer<M>, String> {
        let topic = self.declared(port, false, M::TYPE_NAME)?.to_string();
        open_writer(self.plan, self.spec, &self.bus, &topic)
    }

    fn port_info(&self, port: &str, input: bool) -> Result<PortInfo, String> {
        let p = self
            .ports
            .iter()
            .find(|p| p.name == port && p.is_input() == input)
            .cloned()
            .ok_or_else(|| {
                format!(
                    "task `{}` has no {} port `{port}`",
                    self.spec.name,
                    if input { "input" } else { "output" }
                )
            })?;
        Ok(p)
    }

    /// Untyped reader of input port `port` (LET reads of bytes by the port's layout), stale
    /// when older than its producer's period.
    pub fn raw_reader(&mut self, port: &str) -> Result<RawReader, String> {
        let p = self.port_info(port, true)?;
        let topic = &self.spec.inputs[port];
        let topics = self.plan.deployment.topics(&self.plan.catalog);
        let info = topics
            .get(topic)
            .ok_or_else(|| format!("topic `{topic}` has no writer"))?;
        let mut r = self
            .bus
            .raw_reader(topic, &p.layout, crate::bus::qos::TASK_BUFFER)
            .map_err(|e| e.to_string())?;
        r.set_stale_after(info.writer_period_us * 1000);
        Ok(r)
    }

    /// Untyped single writer of output port `port`.
    pub fn raw_writer(&mut self, port: &str) -> Result<RawWriter, String> {
        let p = self.port_info(port, false)?;
        let topic = &self.spec.outputs[port];
        self.bus
            .raw_writer(topic, &p.layout)
            .map_err(|e| e.to_string())
    }
}

/// The input topic of task `spec` that a declared `[[chain]]` continues from into its output
/// `out_topic`, if one does.
pub fn chain_input_of<'a>(plan: &'a Plan, spec: &TaskSpec, out_topic: &str) -> Option<&'a str> {
    plan.deployment.chains.iter().find_map(|c| {
        c.topics.windows(2).find_map(|w| {
            (w[1] == out_topic && spec.inputs.values().any(|t| *t == w[0])).then(|| w[0].as_str())
        })
    })
}

/// Whether a declared chain continues from input `in_topic` of task `spec` into one of its
/// outputs.
fn continues_a_chain(plan: &Plan, spec: &TaskSpec, in_topic: &str) -> bool {
    plan.deployment.chains.iter().any(|c| {
        c.topics
            .windows(2)
            .any(|w| w[0] == in_topic && spec.outputs.values().any(|t| *t == w[1]))
    })
}

/// A task's single writer of `topic`. When `topic` continues a declared chain from one of the
/// task's inputs, its samples carry that input's origin ([`crate::bus::PathOrigin`]): a chain's
/// latency is measured along its path.
pub fn open_writer<M: Message>(
    plan: &Plan,
    spec: &TaskSpec,
    bus: &Bus,
    topic: &str,
) -> Result<Writer<M>, String> {
    let mut w = bus.writer::<M>(topic).map_err(|e| e.to_string())?;
    if let Some(input) = chain_input_of(plan, spec, topic) {
        w.set_path_origin(bus.path_origin(input));
    }
    Ok(w)
}

/// A task's reader of `topic`, stale when older than the producer's period; a reader slower
/// than its producer samples it (more than a queue's worth between releases is not a loss).
pub fn open_reader<M: Message>(
    plan: &Plan,
    spec: &TaskSpec,
    bus: &Bus,
    topic: &str,
) -> Result<Reader<M>, String> {
    open_port(plan, spec, bus, topic, false)
}

/// A task's queuing reader of `topic` (read with [`Reader::drain_at`]): every sample counts,
/// so a gap is a drop however slow the consumer, and iceoryx2 queues the largest buffer a
/// topic allows (`qos::MAX_BUFFER` samples) between its releases.
pub fn open_queue<M: Message>(
    plan: &Plan,
    spec: &TaskSpec,
    bus: &Bus,
    topic: &str,
) -> Result<Reader<M>, String> {
    open_port(plan, spec, bus, topic, true)
}

/// The service of task `spec`: every runtime builds a task from a reference into its plan;
/// failing that, the one service with a task of that name.
fn service_of<'p>(plan: &'p Plan, spec: &TaskSpec) -> Result<&'p str, String> {
    let tasks = || plan.deployment.tasks();
    if let Some((s, _)) = tasks().find(|(_, t)| std::ptr::eq(*t, spec)) {
        return Ok(&s.name);
    }
    let mut named = tasks().filter(|(_, t)| t.name == spec.name);
    match (named.next(), named.next()) {
        (Some((s, _)), None) => Ok(&s.name),
        _ => Err(format!(
            "task `{}` is not one of the plan's own (build it from a reference into the plan)",
            spec.name
        )),
    }
}

fn open_port<M: Message>(
    plan: &Plan,
    spec: &TaskSpec,
    bus: &Bus,
    topic: &str,
    queue: bool,
) -> Result<Reader<M>, String> {
    let topics = plan.deployment.topics(&plan.catalog);
    let info = topics
        .get(topic)
        .ok_or_else(|| format!("topic `{topic}` has no writer"))?;
    let producer = info.writer_period_us;
    let buffer = if queue {
        crate::bus::qos::MAX_BUFFER
    } else {
        crate::bus::qos::TASK_BUFFER
    };
    // A replay feeds a foreign topic's consumer the receipts it logged when it was flown.
    let receipts = match info.external {
        true => crate::bus::receipt_topic(topic, service_of(plan, spec)?, &spec.name),
        false => String::new(),
    };
    let port_topic = if info.external && plan.externals_from_receipts {
        receipts.as_str()
    } else {
        topic
    };
    let mut r = bus
        .reader::<M>(port_topic, producer * 1000, buffer)
        .map_err(|e| e.to_string())?;
    if continues_a_chain(plan, spec, topic) {
        r.set_path_origin(bus.path_origin(topic));
    }
    if info.external {
        // A foreign writer's samples are stamped at the release that sees them, and logged
        // as stamped, for a replay.
        r.set_stamp_on_receipt(true);
        if !plan.externals_from_receipts {
            r.set_receipt_log(bus.receipt_log::<M>(&receipts).map_err(|e| e.to_string())?);
        }
    } else {
        if !queue {
            r.set_subsampling(spec.period_us > producer * crate::bus::qos::TASK_BUFFER as u64 / 2);
        }
        // A queuing port awaits as a sampling one does (`Reader::drain_at`).
        if spec.await_inputs {
            let (ws, wt) = &info.writer;
            if let Some(w) = plan
                .deployment
                .find_task(ws, wt)
                .filter(|w| !w.is_background())
            {
                r.await_producer(crate::bus::ProducerTimeline {
                    offset_ns: w.offset_us * 1000,
                    period_ns: w.period_us * 1000,
                    let_ns: w.deadline_us() * 1000,
                });
            }
        }
    }
    Ok(r)
}
