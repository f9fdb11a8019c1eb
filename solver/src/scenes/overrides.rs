//! `key=value` overrides of a scene's parameters, checked against the parameter set.
//!
//! A parameter set is any serde struct; its JSON form is the list of keys a user may set.
//! Values are read as JSON (`2`, `0.5`, `[4, 8]`, `"per_length"`) and, failing that, as a
//! bare string (`per_length`), so that shells need no quoting for the common cases.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// An override that cannot be applied.
#[derive(Clone, Debug, PartialEq)]
pub enum OverrideError {
    /// `key=value` was not of that form.
    Syntax(String),
    /// The key is not a parameter of the scene.
    UnknownKey {
        /// The key given.
        key: String,
        /// The keys that exist.
        known: Vec<String>,
    },
    /// The value does not fit the parameter's type, or the result failed validation.
    Invalid {
        /// The key given (empty when the whole set failed validation).
        key: String,
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for OverrideError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OverrideError::Syntax(s) => write!(f, "expected key=value, got `{s}`"),
            OverrideError::UnknownKey { key, known } => write!(
                f,
                "unknown parameter `{key}`; the parameters are: {}",
                known.join(", ")
            ),
            OverrideError::Invalid { key, reason } if key.is_empty() => write!(f, "{reason}"),
            OverrideError::Invalid { key, reason } => write!(f, "parameter `{key}`: {reason}"),
        }
    }
}

impl std::error::Error for OverrideError {}

/// Splits `key=value`.
pub fn parse_assignment(s: &str) -> Result<(String, String), OverrideError> {
    match s.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.trim().to_string())),
        _ => Err(OverrideError::Syntax(s.to_string())),
    }
}

/// Reads a value as JSON, or as a bare string if it is not JSON.
pub fn parse_value(v: &str) -> serde_json::Value {
    serde_json::from_str(v).unwrap_or_else(|_| serde_json::Value::String(v.to_string()))
}

/// The keys of a parameter set: those of its JSON form in declaration order, then any
/// left out of it at their defaults.
pub fn keys<T: Serialize + DeserializeOwned>(base: &T) -> Vec<String> {
    match serde_json::to_value(base) {
        Ok(serde_json::Value::Object(m)) => all_keys::<T>(&m),
        _ => Vec::new(),
    }
}

/// Every key of a parameter set whose JSON form is `map`, including those left out of
/// it at their defaults: serde's own "unknown field" message lists them all.
fn all_keys<T: DeserializeOwned>(map: &serde_json::Map<String, serde_json::Value>) -> Vec<String> {
    let mut probe = map.clone();
    probe.insert("\u{1}".into(), serde_json::Value::Null);
    let mut keys: Vec<String> = map.keys().cloned().collect();
    if let Err(e) = serde_json::from_value::<T>(serde_json::Value::Object(probe)) {
        let text = e.to_string();
        // "expected `a`", "expected `a` or `b`", "expected one of `a`, `b`, …".
        if let Some((_, listed)) = text.split_once("expected") {
            for name in listed.split('`').skip(1).step_by(2) {
                if !keys.iter().any(|k| k == name) {
                    keys.push(name.to_string());
                }
            }
        }
    }
    keys
}

/// `base` with the `key=value` strings of `sets` applied in order ([`apply`]), then
/// checked by `validate`, whose `Err((key, reason))` names the first bad parameter.
pub fn apply_checked<T: Serialize + DeserializeOwned>(
    base: &T,
    sets: &[(String, String)],
    validate: impl Fn(&T) -> Result<(), (&'static str, String)>,
) -> Result<T, OverrideError> {
    let sets: Vec<(String, serde_json::Value)> = sets
        .iter()
        .map(|(k, v)| (k.clone(), parse_value(v)))
        .collect();
    let p: T = apply(base, &sets)?;
    validate(&p).map_err(|(key, reason)| OverrideError::Invalid {
        key: key.to_string(),
        reason,
    })?;
    Ok(p)
}

/// `base` with each `(key, value)` applied in order. Unknown keys and ill-typed values are
/// errors naming the key.
pub fn apply<T: Serialize + DeserializeOwned>(
    base: &T,
    sets: &[(String, serde_json::Value)],
) -> Result<T, OverrideError> {
    let mut value = serde_json::to_value(base).map_err(|e| OverrideError::Invalid {
        key: String::new(),
        reason: e.to_string(),
    })?;
    let map = value
        .as_object_mut()
        .ok_or_else(|| OverrideError::Invalid {
            key: String::new(),
            reason: "parameters are not a key-value set".into(),
        })?;
    for (key, v) in sets {
        match map.get_mut(key) {
            Some(slot) => *slot = v.clone(),
            None => {
                // A parameter left out of the JSON form while at its default (so that
                // adding it did not change the identity of existing jobs) is still a key.
                let known = all_keys::<T>(map);
                if !known.contains(key) {
                    return Err(OverrideError::UnknownKey {
                        key: key.clone(),
                        known,
                    });
                }
                map.insert(key.clone(), v.clone());
            }
        }
        // Check each key on its own so that a type error names the key that caused it.
        let probe = serde_json::Value::Object(map.clone());
        if let Err(e) = serde_json::from_value::<T>(probe) {
            return Err(OverrideError::Invalid {
                key: key.clone(),
                reason: e.to_string(),
            });
        }
    }
    serde_json::from_value(value).map_err(|e| OverrideError::Invalid {
        key: String::new(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize, serde::Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct P {
        f: f64,
        n: usize,
        name: String,
        domain: [f64; 2],
    }

    #[derive(Serialize, serde::Deserialize, Debug, PartialEq, Default)]
    #[serde(deny_unknown_fields, default)]
    struct Q {
        f: f64,
        #[serde(skip_serializing_if = "std::ops::Not::not")]
        adaptive: bool,
    }

    fn base() -> P {
        P {
            f: 1.0,
            n: 3,
            name: "a".into(),
            domain: [1.0, 2.0],
        }
    }

    fn set(k: &str, v: &str) -> (String, serde_json::Value) {
        (k.into(), parse_value(v))
    }

    #[test]
    fn applies_typed_values_and_bare_strings() {
        let p = apply(
            &base(),
            &[
                set("f", "0.25"),
                set("name", "per_length"),
                set("domain", "[4,8]"),
            ],
        )
        .unwrap();
        assert_eq!(p.f, 0.25);
        assert_eq!(p.name, "per_length");
        assert_eq!(p.domain, [4.0, 8.0]);
    }

    #[test]
    fn unknown_and_ill_typed_keys_are_named() {
        let e = apply(&base(), &[set("g", "1")]).unwrap_err();
        assert!(e.to_string().contains("unknown parameter `g`"), "{e}");
        assert!(e.to_string().contains("f, n, name, domain"), "{e}");
        let e = apply(&base(), &[set("n", "-1")]).unwrap_err();
        assert!(e.to_string().starts_with("parameter `n`"), "{e}");
        assert!(parse_assignment("novalue").is_err());
        // A key left out of the JSON form at its default is still a key, and is listed.
        let q = apply(&Q::default(), &[set("adaptive", "true")]).unwrap();
        assert!(q.adaptive);
        assert!(!serde_json::to_string(&Q::default())
            .unwrap()
            .contains("adaptive"));
        let e = apply(&Q::default(), &[set("g", "1")]).unwrap_err();
        assert!(e.to_string().contains("f, adaptive"), "{e}");
        let e = apply(&Q::default(), &[set("adaptive", "3")]).unwrap_err();
        assert!(e.to_string().starts_with("parameter `adaptive`"), "{e}");
        assert_eq!(
            parse_assignment(" f = 2 ").unwrap(),
            ("f".to_string(), "2".to_string())
        );
    }
}
