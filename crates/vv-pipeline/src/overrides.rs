//! `--set PATH=VALUE`: overriding one field of an architecture from the command line.
//!
//! PATH is the dotted chain of serde field names from the top of the arch file
//! (`cycle.skips.texture_bypass`, `datapath.coeff.rounding`); VALUE is RON, exactly as it would
//! be written in the file at that place (`false`, `24`, `0.001`, `HalfEven`,
//! `(index_bits: 6, entry_bits: 16, interpolate: false)`).
//!
//! Nothing here knows the fields of an architecture. The config is serialised to a
//! `serde_json::Value`, which is only used to check the path (an unknown segment is an error
//! listing the keys valid at that level). The new config is then deserialised from that value
//! through [`At`], a deserializer that hands every field over unchanged except the one at the
//! path, which it deserialises from VALUE with RON. The target type's own `Deserialize` drives
//! that parse, so VALUE means exactly what it would mean in the file (identifiers become enum
//! variants, `deny_unknown_fields` rejects a misspelt key inside a struct value). Finally the
//! result is validated by [`ArchConfig::validate`].

use crate::arch::ArchConfig;
use serde::de::{self, DeserializeSeed, Deserializer, IntoDeserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::fmt;

/// One `PATH=VALUE` override.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Override {
    /// The option as given (`cycle.pipelines=2`).
    pub text: String,
    /// The path's segments.
    pub path: Vec<String>,
    /// The value, RON text.
    pub value: String,
}

/// Why an override was refused: the option as given and one line saying why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OverrideError {
    /// The offending option(s) as given, e.g. `cycle.pipelines=0` (several joined by
    /// ` --set ` when a validation error cannot be pinned to one of them).
    pub set: String,
    /// What is wrong, naming the field's path.
    pub msg: String,
}

impl fmt::Display for OverrideError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "--set {}: {}", self.set, self.msg)
    }
}

impl std::error::Error for OverrideError {}

impl Override {
    /// Parses `PATH=VALUE` (split at the first `=`; both sides trimmed).
    pub fn parse(text: &str) -> Result<Override, OverrideError> {
        let err = |msg: &str| OverrideError {
            set: text.to_string(),
            msg: msg.to_string(),
        };
        let Some((path, value)) = text.split_once('=') else {
            return Err(err(
                "expected PATH=VALUE, e.g. cycle.skips.texture_bypass=false",
            ));
        };
        let (path, value) = (path.trim(), value.trim());
        if path.is_empty() {
            return Err(err("empty path before `=`"));
        }
        if value.is_empty() {
            return Err(OverrideError {
                set: text.to_string(),
                msg: format!("field `{path}`: empty value after `=`"),
            });
        }
        let segs: Vec<String> = path.split('.').map(|s| s.trim().to_string()).collect();
        if segs.iter().any(String::is_empty) {
            return Err(OverrideError {
                set: text.to_string(),
                msg: format!("path `{path}` has an empty segment"),
            });
        }
        Ok(Override {
            text: text.to_string(),
            path: segs,
            value: value.to_string(),
        })
    }

    /// The dotted path.
    pub fn path_string(&self) -> String {
        self.path.join(".")
    }

    /// `config` with this override applied (any serde type; no validation). The error is
    /// the message only, naming the path.
    pub fn apply_to<T: Serialize + for<'de> Deserialize<'de>>(
        &self,
        config: &T,
    ) -> Result<T, String> {
        let tree = serde_json::to_value(config)
            .map_err(|e| format!("cannot represent the configuration: {e}"))?;
        check_path(&tree, &self.path)?;
        T::deserialize(At {
            value: &tree,
            path: &self.path,
            text: &self.value,
        })
        .map_err(|e| match e {
            DeError::Value(m) => format!(
                "field `{}`: cannot read `{}`: {m}",
                self.path_string(),
                self.value
            ),
            DeError::Other(m) => format!("field `{}`: {m}", self.path_string()),
        })
    }
}

/// Applies the `PATH=VALUE` options in order, then validates the result. With no options the
/// architecture is returned unchanged.
pub fn apply<S: AsRef<str>>(arch: &ArchConfig, sets: &[S]) -> Result<ArchConfig, OverrideError> {
    if sets.is_empty() {
        return Ok(arch.clone());
    }
    let mut parsed = Vec::with_capacity(sets.len());
    for s in sets {
        parsed.push(Override::parse(s.as_ref())?);
    }
    let mut out = arch.clone();
    for o in &parsed {
        out = o.apply_to(&out).map_err(|msg| OverrideError {
            set: o.text.clone(),
            msg,
        })?;
    }
    if let Err(e) = out.validate() {
        let field: Vec<String> = e
            .path
            .iter()
            .map(|s| match s {
                vv_scene::Seg::Field(f) => f.clone(),
                vv_scene::Seg::Index(i) => i.to_string(),
            })
            .collect();
        // Name the option(s) that touched the invalid field (one is a prefix of the other);
        // when none did (ε no longer representable after narrowing the transparency word),
        // all of them.
        let related: Vec<&Override> = parsed
            .iter()
            .filter(|o| {
                let n = o.path.len().min(field.len());
                o.path[..n] == field[..n]
            })
            .collect();
        let set = match related.last() {
            Some(o) => o.text.clone(),
            None => parsed
                .iter()
                .map(|o| o.text.as_str())
                .collect::<Vec<_>>()
                .join(" --set "),
        };
        return Err(OverrideError {
            set,
            msg: format!(
                "field `{}`: {}",
                vv_scene::locate::path_string(&e.path),
                e.msg
            ),
        });
    }
    Ok(out)
}

/// Checks that `path` names a field of `tree`: every segment but the last must lead to a
/// section (an object), every segment must be one of its keys.
fn check_path(tree: &Value, path: &[String]) -> Result<(), String> {
    let mut v = tree;
    for (i, seg) in path.iter().enumerate() {
        let here = path[..i].join(".");
        match v {
            Value::Object(m) => match m.get(seg) {
                Some(next) => v = next,
                None => {
                    let at = if here.is_empty() {
                        "the top level".to_string()
                    } else {
                        format!("`{here}`")
                    };
                    let keys: Vec<&str> = m.keys().map(String::as_str).collect();
                    return Err(format!(
                        "unknown field `{seg}` at {at} (expected one of: {})",
                        keys.join(", ")
                    ));
                }
            },
            _ => {
                return Err(format!(
                    "field `{here}` is a value, not a section: it has no field `{seg}`"
                ))
            }
        }
    }
    Ok(())
}

/// Errors of [`At`]: from parsing VALUE, or anything else.
#[derive(Debug)]
enum DeError {
    Value(String),
    Other(String),
}

impl fmt::Display for DeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeError::Value(m) | DeError::Other(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for DeError {}

impl de::Error for DeError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        DeError::Other(msg.to_string())
    }
}

/// A deserializer over `value` (a section on the way to the overridden field) that yields its
/// fields unchanged except `path[0]`, which continues along the path; at the path's last
/// segment the field is deserialised from `text` with RON instead.
struct At<'de> {
    value: &'de Value,
    path: &'de [String],
    text: &'de str,
}

impl<'de> Deserializer<'de> for At<'de> {
    type Error = DeError;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, DeError> {
        match self.value {
            Value::Object(m) => visitor.visit_map(Fields {
                iter: m.iter(),
                next: None,
                path: self.path,
                text: self.text,
            }),
            _ => Err(DeError::Other(
                "the path goes into a value that is not a section".into(),
            )),
        }
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, DeError> {
        visitor.visit_some(self)
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, DeError> {
        visitor.visit_newtype_struct(self)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        unit unit_struct seq tuple tuple_struct map struct enum identifier ignored_any
    }
}

/// The fields of one section, for [`At`].
struct Fields<'de> {
    iter: serde_json::map::Iter<'de>,
    /// The value of the key just yielded.
    next: Option<(&'de str, &'de Value)>,
    path: &'de [String],
    text: &'de str,
}

impl<'de> MapAccess<'de> for Fields<'de> {
    type Error = DeError;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, DeError> {
        match self.iter.next() {
            None => Ok(None),
            Some((k, v)) => {
                self.next = Some((k.as_str(), v));
                let key: de::value::StrDeserializer<'_, DeError> = k.as_str().into_deserializer();
                seed.deserialize(key).map(Some)
            }
        }
    }

    fn next_value_seed<S: DeserializeSeed<'de>>(&mut self, seed: S) -> Result<S::Value, DeError> {
        let (k, v) = self
            .next
            .take()
            .ok_or_else(|| DeError::Other("value requested before its key".into()))?;
        match self.path.split_first() {
            Some((head, rest)) if head == k => {
                if rest.is_empty() {
                    ron::Options::default()
                        .from_str_seed(self.text, seed)
                        .map_err(|e| DeError::Value(e.code.to_string()))
                } else {
                    seed.deserialize(At {
                        value: v,
                        path: rest,
                        text: self.text,
                    })
                }
            }
            _ => seed
                .deserialize(v)
                .map_err(|e| DeError::Other(e.to_string())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use vv_fixed::Rounding;

    fn set(sets: &[&str]) -> Result<ArchConfig, OverrideError> {
        apply(&ArchConfig::baseline(), sets)
    }

    fn err(sets: &[&str]) -> String {
        set(sets).unwrap_err().to_string()
    }

    /// Every leaf of a JSON tree: its path and value.
    fn leaves(v: &Value, path: &mut Vec<String>, out: &mut Vec<(Vec<String>, Value)>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    path.push(k.clone());
                    leaves(x, path, out);
                    path.pop();
                }
            }
            _ => out.push((path.clone(), v.clone())),
        }
    }

    fn baseline_leaves() -> Vec<(Vec<String>, Value)> {
        let mut out = Vec::new();
        let tree = serde_json::to_value(ArchConfig::baseline()).unwrap();
        leaves(&tree, &mut Vec::new(), &mut out);
        out
    }

    /// A JSON leaf written as RON (numbers and booleans as themselves, unit variants bare).
    fn ron_text(v: &Value) -> String {
        match v {
            Value::String(s) => s.clone(),
            other => other.to_string(),
        }
    }

    fn at<'v>(tree: &'v Value, path: &[String]) -> &'v Value {
        path.iter().fold(tree, |v, k| &v[k.as_str()])
    }

    #[test]
    fn the_brief_examples_take_effect() {
        let b = ArchConfig::baseline();
        let a = set(&["cycle.skips.texture_bypass=false"]).unwrap();
        assert!(b.cycle.skips.texture_bypass && !a.cycle.skips.texture_bypass);
        assert_eq!(
            ArchConfig {
                cycle: b.cycle,
                ..a.clone()
            },
            b,
            "nothing else changes"
        );
        let a = set(&["algorithm.early_termination=false"]).unwrap();
        assert!(!a.algorithm.early_termination);
        let a = set(&["algorithm.uniform_segments=false"]).unwrap();
        assert!(!a.algorithm.uniform_segments);
        let a = set(&["cycle.skips.setup_culling=false"]).unwrap();
        assert!(!a.cycle.skips.setup_culling);
        let a = set(&["datapath.coeff.total_bits=24"]).unwrap();
        assert_eq!(a.datapath.coeff.total_bits, 24);
        let a = set(&["datapath.coeff.rounding=Truncate"]).unwrap();
        assert_eq!(a.datapath.coeff.rounding, Rounding::Truncate);
        assert_ne!(b.datapath.coeff.rounding, Rounding::Truncate);
        let a = set(&["cycle.pipelines=2"]).unwrap();
        assert_eq!(a.cycle.pipelines, 2);
        let a = set(&["algorithm.w_mode=Centre"]).unwrap();
        assert_eq!(a.algorithm.w_mode, vv_ref::WMode::Centre);
        let a = set(&["algorithm.epsilon=0.01", "cycle.clock_mhz=250"]).unwrap();
        assert_eq!((a.algorithm.epsilon, a.cycle.clock_mhz), (0.01, 250.0));
    }

    #[test]
    fn whole_sections_are_ron_structs() {
        let a = set(&["datapath.recip_lut=(index_bits: 6, entry_bits: 16, interpolate: false)"])
            .unwrap();
        let l = a.datapath.recip_lut;
        assert_eq!((l.index_bits, l.entry_bits, l.interpolate), (6, 16, false));
        let a = set(&[
            "datapath.coeff = (total_bits: 24, frac_bits: 12, signed: true, rounding: HalfUp, overflow: Wrap)",
        ])
        .unwrap();
        let c = a.datapath.coeff;
        assert_eq!((c.total_bits, c.frac_bits), (24, 12));
        assert_eq!(c.rounding, Rounding::HalfUp);
        assert_eq!(c.overflow, vv_fixed::Overflow::Wrap);
        // deny_unknown_fields stays in force inside a struct value, and a struct value must be
        // complete.
        let e =
            err(&["datapath.recip_lut=(index_bits: 6, entry_bits: 16, interpolate: false, x: 1)"]);
        assert!(
            e.contains("field `datapath.recip_lut`") && e.contains('x'),
            "{e}"
        );
        let e = err(&["datapath.recip_lut=(index_bits: 6)"]);
        assert!(e.contains("entry_bits"), "{e}");
    }

    #[test]
    fn unknown_paths_list_the_valid_keys() {
        let e = err(&["cycle.foo=1"]);
        assert!(
            e.starts_with("--set cycle.foo=1: unknown field `foo` at `cycle` (expected one of: "),
            "{e}"
        );
        for k in ["pipelines", "skips", "clock_mhz"] {
            assert!(e.contains(k), "{e}");
        }
        let e = err(&["nope=1"]);
        assert!(
            e.contains("unknown field `nope` at the top level")
                && e.contains("algorithm, area, cycle, datapath"),
            "{e}"
        );
        let e = err(&["algorithm.epsilon.x=1"]);
        assert!(e.contains("`algorithm.epsilon` is a value"), "{e}");
        assert_eq!(e.lines().count(), 1);
    }

    #[test]
    fn bad_values_name_the_field() {
        for (s, want) in [
            ("cycle.pipelines=two", "field `cycle.pipelines`"),
            ("cycle.pipelines=-1", "field `cycle.pipelines`"),
            ("cycle.pipelines=1.5", "field `cycle.pipelines`"),
            (
                "algorithm.early_termination=1",
                "field `algorithm.early_termination`",
            ),
            ("datapath.coeff.rounding=Sideways", "Sideways"),
            (
                "datapath.coeff.total_bits=300",
                "field `datapath.coeff.total_bits`",
            ),
            (
                "cycle.skips.texture_bypass=false true",
                "field `cycle.skips.texture_bypass`",
            ),
        ] {
            let e = err(&[s]);
            assert!(e.starts_with(&format!("--set {s}: ")), "{e}");
            assert!(e.contains(want), "{s}: {e}");
            assert_eq!(e.lines().count(), 1, "{e}");
        }
    }

    #[test]
    fn validation_runs_after_the_overrides() {
        let e = err(&["cycle.pipelines=0"]);
        assert_eq!(
            e,
            "--set cycle.pipelines=0: field `cycle.pipelines`: must be in 1..=64, got 0"
        );
        let e = err(&["datapath.coeff.total_bits=0"]);
        assert!(
            e.starts_with("--set datapath.coeff.total_bits=0: field `datapath.coeff.total_bits`: "),
            "{e}"
        );
        // An error no option touched directly names every option: ε = 1/256 is below the
        // resolution of a transparency word with 6 fraction bits.
        let e = err(&["cycle.pipelines=2", "datapath.transparency.frac_bits=6"]);
        assert!(
            e.starts_with(
                "--set cycle.pipelines=2 --set datapath.transparency.frac_bits=6: field `algorithm.epsilon`: "
            ),
            "{e}"
        );
        // Valid only together: validation sees the final configuration, not each step.
        let a = set(&[
            "datapath.transparency.frac_bits=6",
            "algorithm.epsilon=0.02",
        ])
        .unwrap();
        assert_eq!(a.datapath.transparency.frac_bits, 6);
        // The last override of a field wins.
        let a = set(&["cycle.pipelines=0", "cycle.pipelines=3"]).unwrap();
        assert_eq!(a.cycle.pipelines, 3);
    }

    #[test]
    fn malformed_options() {
        for (s, want) in [
            ("cycle.pipelines", "expected PATH=VALUE"),
            ("=3", "empty path"),
            ("cycle.pipelines=", "empty value"),
            ("cycle..pipelines=2", "empty segment"),
        ] {
            let e = err(&[s]);
            assert!(
                e.starts_with(&format!("--set {s}: ")) && e.contains(want),
                "{e}"
            );
        }
    }

    #[test]
    fn no_overrides_is_the_identity() {
        let b = ArchConfig::baseline();
        assert_eq!(apply::<&str>(&b, &[]).unwrap(), b);
        assert_eq!(b.with_overrides::<&str>(&[]).unwrap(), b);
    }

    #[test]
    fn every_leaf_set_to_itself_round_trips() {
        let b = ArchConfig::baseline();
        let all = baseline_leaves();
        assert!(all.len() > 40, "{}", all.len());
        for (path, v) in all {
            let s = format!("{}={}", path.join("."), ron_text(&v));
            assert_eq!(set(&[&s]).unwrap(), b, "{s}");
        }
    }

    proptest! {
        /// Any integer leaf set to any small value: either the value is there afterwards and
        /// nothing else moved, or the error names the option.
        #[test]
        fn integer_leaves_take_any_value(pick in any::<prop::sample::Index>(), x in 0u32..2000) {
            let ints: Vec<Vec<String>> = baseline_leaves()
                .into_iter()
                .filter(|(_, v)| v.is_u64())
                .map(|(p, _)| p)
                .collect();
            let path = pick.get(&ints);
            let s = format!("{}={x}", path.join("."));
            match set(&[&s]) {
                Ok(a) => {
                    let mut want = serde_json::to_value(ArchConfig::baseline()).unwrap();
                    let mut slot = &mut want;
                    for k in path {
                        slot = &mut slot[k.as_str()];
                    }
                    *slot = Value::from(x);
                    prop_assert_eq!(serde_json::to_value(&a).unwrap(), want);
                }
                Err(e) => {
                    let e = e.to_string();
                    prop_assert!(e.starts_with(&format!("--set {s}: field `")), "{}", e);
                }
            }
        }

        /// Booleans flip and flip back.
        #[test]
        fn boolean_leaves_flip(pick in any::<prop::sample::Index>()) {
            let bools: Vec<(Vec<String>, Value)> = baseline_leaves()
                .into_iter()
                .filter(|(_, v)| v.is_boolean())
                .collect();
            let (path, v) = pick.get(&bools);
            let flipped = !v.as_bool().unwrap();
            let p = path.join(".");
            let a = set(&[&format!("{p}={flipped}")]);
            if let Ok(a) = a {
                let tree = serde_json::to_value(&a).unwrap();
                prop_assert_eq!(at(&tree, path), &Value::Bool(flipped));
                let back = apply(&a, &[format!("{p}={v}")]).unwrap();
                prop_assert_eq!(back, ArchConfig::baseline());
            }
        }
    }

    /// A small stand-in to show the mechanism knows no fields of its own.
    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Toy {
        a: u8,
        inner: Inner,
        maybe: Option<Inner>,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        r: Rounding,
        x: f64,
    }

    #[test]
    fn works_on_any_serde_type() {
        let t = Toy {
            a: 1,
            inner: Inner {
                r: Rounding::HalfEven,
                x: 0.5,
            },
            maybe: Some(Inner {
                r: Rounding::Truncate,
                x: 2.0,
            }),
        };
        let o = Override::parse("inner.r=HalfUp").unwrap();
        assert_eq!(o.apply_to(&t).unwrap().inner.r, Rounding::HalfUp);
        let o = Override::parse("maybe.x=3").unwrap();
        assert_eq!(o.apply_to(&t).unwrap().maybe.unwrap().x, 3.0);
        let o = Override::parse("maybe=None").unwrap();
        assert_eq!(o.apply_to(&t).unwrap().maybe, None);
        let o = Override::parse("a=256").unwrap();
        assert!(o.apply_to(&t).unwrap_err().contains("field `a`"));
    }
}
