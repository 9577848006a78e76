//! A bundle: service kinds whose binaries ship with the program that runs them, known
//! in-process, with what the generic core asks of them.
//!
//! The core (this schema, the launcher, the report) knows no task kind and no message type. A
//! deployment is loaded *with* a bundle, which says which kinds its binaries provide, which
//! top-level tables of the deployment file are its own (and checks them), which files those
//! name, what it refuses before a run, how to build its tasks in one process (lockstep, replay),
//! and how a run is scored into a report section of its own. The flight bundle
//! (`crate::flight::FLIGHT`) is one; [`NoBundle`] is the empty one. A user's binaries need none
//! of this: they describe themselves with `--describe`.

use super::{Catalog, ConfigError, Deployment, KindInfo, LoadedDeployment, Plan, TaskSpec};
use crate::bus::Domain;
use crate::exec::Task;
use crate::msg::MessageLayout;
use std::collections::BTreeMap;
use std::path::Path;

/// Auxiliary files by key: (origin, text), read once at load and handed to the services in the
/// plan, so that no service needs file access.
pub type Files = BTreeMap<String, (String, String)>;

/// A refusal of the bundle's own, before anything starts.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleRefusal {
    /// The file to mend.
    pub file: String,
    pub message: String,
    pub fix: String,
}

/// One section of a run's report, produced by the bundle's [`Evaluator`].
#[derive(Debug, Clone)]
pub struct Section {
    /// Its key in `report.json`.
    pub name: String,
    pub value: serde_json::Value,
    /// What the printed report says of it.
    pub text: String,
}

/// Scores a run from what it recorded: sees every recorded sample, in order, then writes its
/// report sections and plots.
pub trait Evaluator: Send {
    /// One recorded sample of `topic` (message type `type_name`), as its bytes.
    fn observe(&mut self, topic: &str, type_name: &str, bytes: &[u8]);
    /// The report sections of deployment `d` (none if the run had nothing to score).
    fn sections(&self, d: &Deployment) -> Vec<Section>;
    /// Writes its plots into `dir` (SVG); `title` names the run.
    fn plots(&self, _dir: &Path, _title: &str) -> Result<(), String> {
        Ok(())
    }
}

/// The evaluator of a bundle that scores nothing.
pub struct NoEvaluation;

impl Evaluator for NoEvaluation {
    fn observe(&mut self, _: &str, _: &str, _: &[u8]) {}
    fn sections(&self, _: &Deployment) -> Vec<Section> {
        Vec::new()
    }
}

/// What a bundle brings (see the module docs). Every method but the first two has a default
/// that adds nothing.
pub trait Bundle: Sync {
    /// Names the bundle in messages.
    fn name(&self) -> &'static str;
    /// Every kind, with the service binary (a bare name, found beside `skybus`) that runs it.
    fn kinds(&self) -> Vec<(KindInfo, &'static str)>;
    /// Message types a deployment may name by type name (`[[external]] writes`, declared
    /// ports) besides those on the kinds' ports.
    fn messages(&self) -> Vec<MessageLayout> {
        Vec::new()
    }
    /// The top-level tables of a deployment file that are the bundle's.
    fn sections(&self) -> &'static [&'static str] {
        &[]
    }
    /// The deployment flown without a file (`cargo run --release`): (origin, text).
    fn default_deployment(&self) -> Option<(&'static str, &'static str)> {
        None
    }
    /// Checks the bundle's sections of `d` and reads the files they name, relative to `base`
    /// (`None`: the embedded default, whose files are embedded too).
    fn load(
        &self,
        _d: &Deployment,
        _base: Option<&Path>,
        _origin: &str,
    ) -> Result<Files, ConfigError> {
        Ok(Files::new())
    }
    /// Refuses a deployment the bundle's services could not fly (checked by `check` and before
    /// every run, after the deployment itself loaded).
    fn admit(&self, _loaded: &LoadedDeployment) -> Result<(), BundleRefusal> {
        Ok(())
    }
    /// Builds task `spec` in this process, opening its ports on `domain` as node `node`;
    /// `None` when its kind is not the bundle's.
    fn build(
        &self,
        _plan: &Plan,
        _spec: &TaskSpec,
        _domain: &Domain,
        _node: &str,
    ) -> Option<Result<Box<dyn Task>, String>> {
        None
    }
    /// [`Bundle::build`], with an error naming the kind when it is not the bundle's.
    fn build_task(
        &self,
        plan: &Plan,
        spec: &TaskSpec,
        domain: &Domain,
        node: &str,
    ) -> Result<Box<dyn Task>, String> {
        self.build(plan, spec, domain, node).unwrap_or_else(|| {
            Err(format!(
                "kind `{}` is not one of bundle `{}`'s",
                spec.kind,
                self.name()
            ))
        })
    }
    /// Whether [`Bundle::build`] builds tasks of `kind`.
    fn builds(&self, kind: &str) -> bool {
        self.kinds().iter().any(|(k, _)| k.name == kind)
    }
    /// A fresh scorer for a run of `d`.
    fn evaluator(&self, _d: &Deployment) -> Box<dyn Evaluator> {
        Box::new(NoEvaluation)
    }
}

impl std::fmt::Debug for dyn Bundle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "bundle `{}`", self.name())
    }
}

/// The bundle with no kinds: a deployment of user binaries only.
pub struct NoBundle;

impl Bundle for NoBundle {
    fn name(&self) -> &'static str {
        "none"
    }
    fn kinds(&self) -> Vec<(KindInfo, &'static str)> {
        Vec::new()
    }
}

/// [`NoBundle`], as the plan's default: a service reading `plan.json` builds its tasks with
/// its own constructors and needs no bundle.
pub fn no_bundle() -> &'static dyn Bundle {
    &NoBundle
}

impl Catalog {
    /// The kinds `bundle` provides, known without running anything.
    pub fn of_bundle(bundle: &dyn Bundle) -> Self {
        let mut c = Catalog::default();
        for (k, binary) in bundle.kinds() {
            c.provides
                .entry(binary.to_string())
                .or_default()
                .push(k.name.clone());
            c.kinds.insert(k.name.clone(), k);
        }
        for m in bundle.messages() {
            c.messages.insert(m.type_name.clone(), m);
        }
        c
    }
}
