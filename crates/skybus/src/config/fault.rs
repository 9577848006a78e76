//! Faults to inject (`skybus run … --inject FAULT@SECONDS`): what a test rig does to a flying
//! deployment to prove it keeps flying.
//!
//! - `kill:SERVICE` — SIGKILL of the service's process;
//! - `stop:SERVICE:SECS` — SIGSTOP, SIGCONT after SECS (unless the health monitor acted first);
//! - `overrun:TASK:MICROS` — the task's release at that time spins MICROS past its work;
//! - `garbage:TOPIC` — a foreign process tries to publish malformed samples on the topic;
//! - `slow-reader:TOPIC` — a reader that takes one sample a second joins the topic;
//! - `corrupt:TOPIC` — the topic's writer publishes wrong but valid-looking values.
//!
//! `launch::inject` carries each out at its logical time and reports it as a health event.

use serde::{Deserialize, Serialize};

/// One fault and when (logical ns).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InjectedFault {
    /// Logical time of the fault, ns.
    pub at_ns: u64,
    /// The fault.
    pub what: Injection,
}

/// What a fault does (see the module's list).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Injection {
    /// SIGKILL of the service's process.
    Kill {
        /// The service.
        service: String,
    },
    /// SIGSTOP of the service's process, SIGCONT after `for_ns` (unless the health monitor
    /// acted first).
    Stop {
        /// The service.
        service: String,
        /// How long the process stays stopped, ns.
        for_ns: u64,
    },
    /// The task's release at that time spins `spin_ns` past its work.
    Overrun {
        /// The task.
        task: String,
        /// Extra spinning, ns.
        spin_ns: u64,
    },
    /// The task's release at that time never returns: a loop at its priority (or in its
    /// reservation) until the process is stopped.
    Runaway {
        /// The task.
        task: String,
    },
    /// The service's process allocates and touches `mib_per_s` MiB every second from then on
    /// (a memory leak), until its memory limit stops it.
    Leak {
        /// The service.
        service: String,
        /// MiB per second.
        mib_per_s: u64,
    },
    /// A foreign process tries to publish malformed samples on the topic.
    Garbage {
        /// The topic.
        topic: String,
    },
    /// A reader that takes one sample a second joins the topic.
    SlowReader {
        /// The topic.
        topic: String,
    },
    /// The topic's writer publishes wrong but valid-looking values from then on (its first
    /// payload field off by 0.001).
    Corrupt {
        /// The topic.
        topic: String,
    },
}

impl std::fmt::Display for InjectedFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = self.at_ns as f64 * 1e-9;
        match &self.what {
            Injection::Kill { service } => write!(f, "kill:{service}@{at}"),
            Injection::Stop { service, for_ns } => {
                write!(f, "stop:{service}:{}@{at}", *for_ns as f64 * 1e-9)
            }
            Injection::Overrun { task, spin_ns } => {
                write!(f, "overrun:{task}:{}@{at}", spin_ns / 1000)
            }
            Injection::Runaway { task } => write!(f, "runaway:{task}@{at}"),
            Injection::Leak { service, mib_per_s } => write!(f, "leak:{service}:{mib_per_s}@{at}"),
            Injection::Garbage { topic } => write!(f, "garbage:{topic}@{at}"),
            Injection::SlowReader { topic } => write!(f, "slow-reader:{topic}@{at}"),
            Injection::Corrupt { topic } => write!(f, "corrupt:{topic}@{at}"),
        }
    }
}

fn seconds(what: &str, s: &str) -> Result<u64, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("{what} `{s}` is not a number of seconds"))?;
    if !(v.is_finite() && (0.0..=86_400.0).contains(&v)) {
        return Err(format!("{what} {s} s is out of range (0 … 86400)"));
    }
    Ok((v * 1e9).round() as u64)
}

impl std::str::FromStr for InjectedFault {
    type Err = String;

    /// `KIND:ARGS@SECONDS`, e.g. `stop:roll-autopilot:2@3.5`.
    fn from_str(s: &str) -> Result<Self, String> {
        let usage = "FAULT@SECONDS with FAULT one of kill:SERVICE, stop:SERVICE:SECS, overrun:TASK:MICROS, runaway:TASK, leak:SERVICE:MIB_PER_S, garbage:TOPIC, slow-reader:TOPIC, corrupt:TOPIC";
        let (fault, at) = s
            .rsplit_once('@')
            .ok_or_else(|| format!("`{s}`: expected {usage}"))?;
        let at_ns = seconds("the time", at)?;
        let parts: Vec<&str> = fault.split(':').collect();
        let name = |i: usize| -> Result<String, String> {
            parts
                .get(i)
                .filter(|p| !p.is_empty())
                .map(|p| p.to_string())
                .ok_or_else(|| format!("`{s}`: expected {usage}"))
        };
        let what = match (parts[0], parts.len()) {
            ("kill", 2) => Injection::Kill { service: name(1)? },
            ("stop", 3) => Injection::Stop {
                service: name(1)?,
                for_ns: seconds("the stop's length", parts[2])?,
            },
            ("overrun", 3) => {
                let us: u64 = parts[2]
                    .parse()
                    .ok()
                    .filter(|&u| (1..=10_000_000).contains(&u))
                    .ok_or_else(|| format!("`{s}`: MICROS must be 1 … 10000000"))?;
                Injection::Overrun {
                    task: name(1)?,
                    spin_ns: us * 1000,
                }
            }
            ("runaway", 2) => Injection::Runaway { task: name(1)? },
            ("leak", 3) => Injection::Leak {
                service: name(1)?,
                mib_per_s: parts[2]
                    .parse()
                    .ok()
                    .filter(|&m| (1..=100_000).contains(&m))
                    .ok_or_else(|| format!("`{s}`: MIB_PER_S must be 1 … 100000"))?,
            },
            ("garbage", 2) => Injection::Garbage { topic: name(1)? },
            ("slow-reader", 2) => Injection::SlowReader { topic: name(1)? },
            ("corrupt", 2) => Injection::Corrupt { topic: name(1)? },
            _ => return Err(format!("`{s}`: expected {usage}")),
        };
        Ok(InjectedFault { at_ns, what })
    }
}

impl InjectedFault {
    /// Checks the fault against the deployment: its service, task or topic exists, and it falls
    /// inside the run.
    pub fn check(&self, d: &super::Deployment, catalog: &super::Catalog) -> Result<(), String> {
        if self.at_ns >= d.duration_ns() {
            return Err(format!(
                "`{self}`: after the run's end ({} s)",
                d.duration_s
            ));
        }
        let service = |n: &str| {
            d.services
                .iter()
                .any(|s| s.name == n)
                .then_some(())
                .ok_or_else(|| format!("`{self}`: no service `{n}` in `{}`", d.name))
        };
        match &self.what {
            Injection::Kill { service: s }
            | Injection::Stop { service: s, .. }
            | Injection::Leak { service: s, .. } => service(s),
            Injection::Overrun { task, .. } | Injection::Runaway { task } => d
                .tasks()
                .any(|(_, t)| &t.name == task)
                .then_some(())
                .ok_or_else(|| format!("`{self}`: no task `{task}` in `{}`", d.name)),
            Injection::Garbage { topic }
            | Injection::SlowReader { topic }
            | Injection::Corrupt { topic } => d
                .topics(catalog)
                .contains_key(topic)
                .then_some(())
                .ok_or_else(|| format!("`{self}`: no topic `{topic}` in `{}`", d.name)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_refuse_nonsense() {
        let f: InjectedFault = "stop:roll-autopilot:2.5@3".parse().unwrap();
        assert_eq!(f.at_ns, 3_000_000_000);
        assert_eq!(
            f.what,
            Injection::Stop {
                service: "roll-autopilot".into(),
                for_ns: 2_500_000_000
            }
        );
        assert_eq!(f.to_string(), "stop:roll-autopilot:2.5@3");
        let r: InjectedFault = "runaway:filter@3".parse().unwrap();
        assert_eq!(
            r.what,
            Injection::Runaway {
                task: "filter".into()
            }
        );
        assert_eq!(r.to_string(), "runaway:filter@3");
        let l: InjectedFault = "leak:deck-predictor:200@2".parse().unwrap();
        assert_eq!(l.to_string(), "leak:deck-predictor:200@2");
        let o: InjectedFault = "overrun:filter:3000@1.5".parse().unwrap();
        assert_eq!(
            o.what,
            Injection::Overrun {
                task: "filter".into(),
                spin_ns: 3_000_000
            }
        );
        for bad in [
            "kill:imu",
            "kill:@3",
            "stop:imu@3",
            "overrun:filter:0@1",
            "overrun:filter:x@1",
            "explode:imu@1",
            "kill:imu@nan",
            "kill:imu@-1",
            "garbage:a:b@1",
            "runaway:@1",
            "leak:deck-predictor@1",
            "leak:deck-predictor:0@1",
            "runaway:filter:5@1",
        ] {
            assert!(bad.parse::<InjectedFault>().is_err(), "{bad} was accepted");
        }
    }
}
