//! What one job is, and its identity: the SHA-256 of the canonical JSON of (scene, mode,
//! cycles, full parameters, dependencies). Submitting a study twice, or two studies that
//! share a job, therefore adds it once.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};

/// A value of one parameter taken from another job's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepSpec {
    /// The parameter it sets.
    pub param: String,
    /// The upstream job's key.
    pub upstream_key: String,
    /// The upstream metric.
    pub metric: String,
}

/// One job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    /// Scene name.
    pub scene: String,
    /// Mode of the scene.
    pub mode: String,
    /// Duration in cycles.
    pub cycles: f64,
    /// The full parameter set (scene defaults filled in).
    pub params: Value,
    /// Parameters taken from other jobs' results (their value in `params` is a placeholder).
    pub deps: Vec<DepSpec>,
}

impl JobSpec {
    /// The job's key: hex SHA-256 of its canonical JSON.
    pub fn key(&self) -> String {
        let v = serde_json::to_value(self).expect("job spec serialises");
        let mut h = Sha256::new();
        h.update(canonical_json(&v).as_bytes());
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// JSON with object keys sorted at every level and no spaces; numbers in serde_json's
/// shortest round-trip form. Python's `json.dumps(v, sort_keys=True, separators=(",", ":"))`
/// gives the same text for the same values.
pub fn canonical_json(v: &Value) -> String {
    let mut out = String::new();
    write_canonical(v, &mut out);
    out
}

fn write_canonical(v: &Value, out: &mut String) {
    match v {
        Value::Object(m) => {
            let mut keys: Vec<&String> = m.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&serde_json::to_string(k).expect("string serialises"));
                out.push(':');
                write_canonical(&m[*k], out);
            }
            out.push('}');
        }
        Value::Array(a) => {
            out.push('[');
            for (i, x) in a.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(x, out);
            }
            out.push(']');
        }
        other => out.push_str(&serde_json::to_string(other).expect("value serialises")),
    }
}

/// A job's swept values for people: `f=0.86 force_scale=1.0` (strings unquoted).
pub fn swept_text<'a>(labels: impl IntoIterator<Item = (&'a String, &'a Value)>) -> String {
    labels
        .into_iter()
        .map(|(k, v)| format!("{k}={}", v.to_string().trim_matches('"')))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Hex SHA-256 of bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn canonical_json_sorts_keys_at_every_level() {
        let a = json!({"b": 1, "a": {"d": [1, 2.5], "c": "x"}});
        assert_eq!(canonical_json(&a), r#"{"a":{"c":"x","d":[1,2.5]},"b":1}"#);
    }

    #[test]
    fn key_depends_on_every_part_of_the_spec() {
        let spec = JobSpec {
            scene: "ch3".into(),
            mode: "driven".into(),
            cycles: 2.0,
            params: json!({"f": 1.0, "a": 0.5}),
            deps: vec![],
        };
        let same = JobSpec {
            params: json!({"a": 0.5, "f": 1.0}),
            ..spec.clone()
        };
        assert_eq!(spec.key(), same.key());
        assert_eq!(spec.key().len(), 64);
        let other = JobSpec {
            cycles: 3.0,
            ..spec.clone()
        };
        assert_ne!(spec.key(), other.key());
        let dep = JobSpec {
            deps: vec![DepSpec {
                param: "f".into(),
                upstream_key: "k".into(),
                metric: "m".into(),
            }],
            ..spec.clone()
        };
        assert_ne!(spec.key(), dep.key());
    }
}
