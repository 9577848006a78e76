//! `[[expect]]`: what a run must show, checked after it from its recording and its report, and
//! written as JUnit XML (`run --junit FILE`) for the test bench's own tooling: one test case per
//! expectation, one per task's deadlines (own misses fail it; misses that were all the
//! platform's skip it, saying so).

use super::mcap_file::Stream;
use crate::config::{Deployment, ExpectSpec};
use std::collections::BTreeMap;

pub use crate::report::ExpectationResult;

/// Checks every expectation of `d` against the recorded `streams` and the run's `report` (as
/// JSON, bundles' sections included).
pub fn evaluate(
    d: &Deployment,
    streams: &BTreeMap<String, Stream>,
    report: &serde_json::Value,
) -> Vec<ExpectationResult> {
    d.expectations
        .iter()
        .map(|e| {
            let (passed, detail, checked) = if e.field.is_some() {
                field(e, streams)
            } else {
                single(e, value_of(e, report))
            };
            ExpectationResult {
                name: e.name.clone().unwrap_or_else(|| e.describe()),
                passed,
                detail,
                checked,
            }
        })
        .collect()
}

/// The topics whose samples the expectations of `d` read (the recorder keeps them).
pub fn recorded_topics(d: &Deployment) -> Vec<String> {
    d.expectations
        .iter()
        .filter(|e| e.field.is_some())
        .filter_map(|e| e.topic.clone())
        .collect()
}

/// A counter or a report value, if the report has it.
fn value_of(e: &ExpectSpec, report: &serde_json::Value) -> Result<f64, String> {
    let v = match (&e.topic, &e.counter, &e.report) {
        (Some(t), Some(c), _) => report["topics"]
            .as_array()
            .and_then(|a| a.iter().find(|x| x["name"] == t.as_str()))
            .map(|x| x[c.as_str()].clone())
            .ok_or_else(|| format!("the report has no topic `{t}`"))?,
        (_, _, Some(p)) => report
            .pointer(p)
            .cloned()
            .ok_or_else(|| format!("the report has nothing at `{p}`"))?,
        _ => return Err("no target".into()),
    };
    v.as_f64()
        .or_else(|| v.as_bool().map(|b| b as u8 as f64))
        .ok_or_else(|| format!("not a number: {v}"))
}

fn single(e: &ExpectSpec, v: Result<f64, String>) -> (bool, String, u64) {
    match v {
        Ok(v) if e.holds(v) => (true, format!("{v}"), 1),
        Ok(v) => (false, format!("{v}: not {}", bounds(e)), 1),
        Err(why) => (false, why, 0),
    }
}

fn bounds(e: &ExpectSpec) -> String {
    e.bounds()
}

/// Every sample of the field in the window: the first that breaks a bound fails it.
fn field(e: &ExpectSpec, streams: &BTreeMap<String, Stream>) -> (bool, String, u64) {
    let (Some(topic), Some(name)) = (&e.topic, &e.field) else {
        return (false, "no target".into(), 0);
    };
    let Some(s) = streams.get(topic) else {
        return (false, format!("`{topic}` is not in the recording"), 0);
    };
    let from = e.from_s.map_or(0, |t| (t * 1e9).round() as u64);
    let to = e.to_s.map_or(u64::MAX, |t| (t * 1e9).round() as u64);
    let (mut n, mut lo, mut hi) = (0u64, f64::INFINITY, f64::NEG_INFINITY);
    for (_, b) in &s.samples {
        let t = crate::bus::header_of(b).logical_ns;
        if t < from || t > to {
            continue;
        }
        let Some(v) = s.layout.value_of(b, name) else {
            return (false, format!("`{topic}` has no field `{name}`"), n);
        };
        n += 1;
        if !e.holds(v) {
            return (
                false,
                format!("at {:.3} s: {v}, not {}", t as f64 * 1e-9, bounds(e)),
                n,
            );
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if n == 0 {
        return (false, format!("no sample of `{topic}` in the window"), 0);
    }
    (true, format!("{n} samples, {lo} to {hi}"), n)
}

/// One JUnit test case.
#[derive(Debug, Clone, PartialEq)]
pub struct TestCase {
    /// JUnit `classname`: the deployment and the concern (`expect`, `deadlines`).
    pub class: String,
    /// JUnit `name`.
    pub name: String,
    /// Why it failed (none: passed or skipped).
    pub failure: Option<String>,
    /// Why it was skipped (a platform miss).
    pub skipped: Option<String>,
}

/// The test cases of a run: its expectations, then every periodic task's deadlines.
pub fn test_cases(report: &crate::report::Report) -> Vec<TestCase> {
    let suite = &report.deployment;
    let mut v: Vec<TestCase> = report
        .expectations
        .iter()
        .map(|e| TestCase {
            class: format!("skybus.{suite}.expect"),
            name: e.name.clone(),
            failure: (!e.passed).then(|| e.detail.clone()),
            skipped: None,
        })
        .collect();
    for t in &report.tasks {
        let missed = t.misses + t.skipped;
        v.push(TestCase {
            class: format!("skybus.{suite}.deadline"),
            name: format!("{}/{}", t.service, t.name),
            failure: (t.own_misses > 0).then(|| {
                format!(
                    "{} deadline misses of its own in {} releases (deadline {} µs, max response {:.1} µs)",
                    t.own_misses, t.releases, t.deadline_us, t.response_us.max
                )
            }),
            skipped: (t.own_misses == 0 && missed > 0).then(|| {
                format!(
                    "{missed} misses or skipped releases, every one during a platform stall (the host took the core): not the task's"
                )
            }),
        });
    }
    v
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// JUnit XML of `cases`, one suite named `suite`, `seconds` long.
pub fn junit_xml(suite: &str, seconds: f64, cases: &[TestCase]) -> String {
    let failures = cases.iter().filter(|c| c.failure.is_some()).count();
    let skipped = cases.iter().filter(|c| c.skipped.is_some()).count();
    let mut x = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\" errors=\"0\" skipped=\"{skipped}\" time=\"{seconds:.3}\">\n",
        escape(suite),
        cases.len()
    );
    for c in cases {
        x.push_str(&format!(
            "    <testcase classname=\"{}\" name=\"{}\" time=\"0\"",
            escape(&c.class),
            escape(&c.name)
        ));
        match (&c.failure, &c.skipped) {
            (Some(f), _) => x.push_str(&format!(
                ">\n      <failure message=\"{}\"/>\n    </testcase>\n",
                escape(f)
            )),
            (None, Some(s)) => x.push_str(&format!(
                ">\n      <skipped message=\"{}\"/>\n    </testcase>\n",
                escape(s)
            )),
            (None, None) => x.push_str("/>\n"),
        }
    }
    x.push_str("  </testsuite>\n</testsuites>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_hold_or_not() {
        let e = ExpectSpec {
            within: Some(crate::config::Within {
                value: 0.5,
                tolerance: 0.1,
            }),
            max: Some(0.55),
            ..Default::default()
        };
        assert!(e.holds(0.5) && e.holds(0.55) && !e.holds(0.56) && !e.holds(0.39));
        assert!(!e.holds(f64::NAN));
    }

    #[test]
    fn junit_escapes_and_counts() {
        let x = junit_xml(
            "s",
            1.0,
            &[
                TestCase {
                    class: "c".into(),
                    name: "a<b".into(),
                    failure: Some("x \"y\"".into()),
                    skipped: None,
                },
                TestCase {
                    class: "c".into(),
                    name: "ok".into(),
                    failure: None,
                    skipped: None,
                },
            ],
        );
        assert!(x.contains("tests=\"2\" failures=\"1\""), "{x}");
        assert!(x.contains("a&lt;b") && x.contains("x &quot;y&quot;"), "{x}");
    }
}
