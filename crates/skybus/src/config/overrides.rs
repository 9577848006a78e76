//! `--set KEY=VALUE`: a value of the deployment file replaced from the command line, checked
//! exactly as if the file said it.
//!
//! KEY is a dotted path through the file's tables (`exec.spin_margin_us`,
//! `roll_autopilot.bank_command_rate_deg_s`); an array of tables is entered by the `name` of an
//! element or its index (`service.imu.task.imu.wcet_us`, `chain.0.topics`). VALUE is a TOML
//! value (`13.1`, `true`, `"fifo"`, `[0, 1]`); anything that does not parse as one is taken as
//! a string, so `--set aircraft.file=a320.toml` needs no quotes.

use super::ConfigError;

/// One `--set KEY=VALUE`.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The dotted path, split.
    pub path: Vec<String>,
    /// The value that replaces the file's.
    pub value: toml::Value,
    /// As given, for the report.
    pub text: String,
}

impl std::str::FromStr for Override {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: give KEY=VALUE (e.g. exec.spin_margin_us=50)"))?;
        let path: Vec<String> = key
            .trim()
            .split('.')
            .map(|p| p.trim().to_string())
            .collect();
        if path.iter().any(String::is_empty) {
            return Err(format!("`{s}`: `{key}` is not a dotted key"));
        }
        let v = value.trim();
        let value = toml::from_str::<toml::Table>(&format!("v = {v}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(v.to_string()));
        Ok(Self {
            path,
            value,
            text: s.to_string(),
        })
    }
}

impl Override {
    /// Sets the value in `table` (the whole file), naming `origin` in errors; on an error the
    /// table is left as it was.
    pub fn apply(&self, table: &mut toml::Table, origin: &str) -> Result<(), ConfigError> {
        let mut root = toml::Value::Table(std::mem::take(table));
        let result = set(&mut root, &self.path, &self.value);
        if let toml::Value::Table(t) = root {
            *table = t;
        }
        result.map_err(|problem| ConfigError::Invalid {
            file: format!("{origin} (--set)"),
            key: self.path.join("."),
            problem: if problem.starts_with("has no") {
                format!("the file {problem}")
            } else {
                problem
            },
            fix: "give a dotted path to a value of the file: tables by key, arrays of tables by an element's name or index".into(),
        })
    }
}

/// Sets `path` below `v` to `value` (only once the whole path is found).
fn set(v: &mut toml::Value, path: &[String], value: &toml::Value) -> Result<(), String> {
    let (seg, rest) = path.split_first().expect("a path has a key");
    if rest.is_empty() {
        return match v {
            toml::Value::Table(t) => {
                t.insert(seg.clone(), value.clone());
                Ok(())
            }
            toml::Value::Array(a) => match seg.parse::<usize>() {
                Ok(i) if i < a.len() => {
                    a[i] = value.clone();
                    Ok(())
                }
                _ => Err(format!("`{seg}` is not an index of the array")),
            },
            _ => Err(format!("there is no table to hold `{seg}`")),
        };
    }
    match step(v, seg) {
        Some(next) => set(next, rest, value).map_err(|e| {
            if e.starts_with("has no") {
                format!("`{seg}` {e}")
            } else {
                e
            }
        }),
        None => Err(format!("has no `{seg}`")),
    }
}

/// One step down: a table's key, or an array-of-tables element by `name` or index.
fn step<'a>(v: &'a mut toml::Value, seg: &str) -> Option<&'a mut toml::Value> {
    match v {
        toml::Value::Table(t) => t.get_mut(seg),
        toml::Value::Array(a) => {
            if let Ok(i) = seg.parse::<usize>() {
                return a.get_mut(i);
            }
            a.iter_mut().find(|e| {
                e.get("name")
                    .and_then(|n| n.as_str())
                    .is_some_and(|n| n == seg)
            })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn a_value_is_set_through_tables_and_named_array_elements() {
        let mut t = table(
            "[exec]\nspin_margin_us = 0\n[[service]]\nname = \"imu\"\n[[service.task]]\nname = \"imu\"\nwcet_us = 50\n",
        );
        "exec.spin_margin_us=40"
            .parse::<Override>()
            .unwrap()
            .apply(&mut t, "f.toml")
            .unwrap();
        "service.imu.task.imu.wcet_us=60"
            .parse::<Override>()
            .unwrap()
            .apply(&mut t, "f.toml")
            .unwrap();
        "service.0.binary=path/to/bin"
            .parse::<Override>()
            .unwrap()
            .apply(&mut t, "f.toml")
            .unwrap();
        assert_eq!(t["exec"]["spin_margin_us"].as_integer(), Some(40));
        assert_eq!(t["service"][0]["task"][0]["wcet_us"].as_integer(), Some(60));
        assert_eq!(t["service"][0]["binary"].as_str(), Some("path/to/bin"));
    }

    #[test]
    fn a_path_that_is_not_in_the_file_is_refused_by_name() {
        let mut t = table("[exec]\nspin_margin_us = 0\n");
        let e = "scenario.foo.bar=1"
            .parse::<Override>()
            .unwrap()
            .apply(&mut t, "f.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("scenario.foo.bar") && e.contains("has no `scenario`"),
            "{e}"
        );
        let e = "exec.foo.bar=1"
            .parse::<Override>()
            .unwrap()
            .apply(&mut t, "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`exec` has no `foo`"), "{e}");
        // The table is left whole.
        assert_eq!(t["exec"]["spin_margin_us"].as_integer(), Some(0));
        assert!("novalue".parse::<Override>().is_err());
        assert!("a..b=1".parse::<Override>().is_err());
    }

    #[test]
    fn values_are_toml_or_else_strings() {
        let o: Override = "x=13.5".parse().unwrap();
        assert_eq!(o.value.as_float(), Some(13.5));
        let o: Override = "x=[0, 1]".parse().unwrap();
        assert_eq!(o.value.as_array().map(Vec::len), Some(2));
        let o: Override = "x=a320.toml".parse().unwrap();
        assert_eq!(o.value.as_str(), Some("a320.toml"));
        let o: Override = "x=\"fifo\"".parse().unwrap();
        assert_eq!(o.value.as_str(), Some("fifo"));
    }
}
