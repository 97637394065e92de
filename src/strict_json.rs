//! JSON as gridfuse reads it from files: like `serde_json::from_str::<Value>`, but an
//! object that names a key twice is an error naming the key (serde_json keeps the last
//! value silently, so `{"odom_pose": [...], "odom_pose": [...]}` would map one of two
//! poses without a word).

use std::fmt;

use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

/// A JSON value whose objects have unique keys.
struct Unique(Value);

impl<'de> de::Deserialize<'de> for Unique {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Unique, D::Error> {
        d.deserialize_any(UniqueVisitor)
    }
}

struct UniqueVisitor;

impl<'de> Visitor<'de> for UniqueVisitor {
    type Value = Unique;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Unique, E> {
        Ok(Unique(Value::Bool(v)))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Unique, E> {
        Ok(Unique(Value::from(v)))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Unique, E> {
        Ok(Unique(Value::from(v)))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Unique, E> {
        Ok(Unique(
            serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number),
        ))
    }
    fn visit_str<E>(self, v: &str) -> Result<Unique, E> {
        Ok(Unique(Value::String(v.to_owned())))
    }
    fn visit_string<E>(self, v: String) -> Result<Unique, E> {
        Ok(Unique(Value::String(v)))
    }
    fn visit_unit<E>(self) -> Result<Unique, E> {
        Ok(Unique(Value::Null))
    }
    fn visit_none<E>(self) -> Result<Unique, E> {
        Ok(Unique(Value::Null))
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Unique, D::Error> {
        de::Deserialize::deserialize(d)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Unique, A::Error> {
        let mut v = Vec::new();
        while let Some(Unique(x)) = seq.next_element()? {
            v.push(x);
        }
        Ok(Unique(Value::Array(v)))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Unique, A::Error> {
        let mut m = Map::new();
        while let Some(k) = map.next_key::<String>()? {
            let Unique(v) = map.next_value()?;
            if m.contains_key(&k) {
                return Err(de::Error::custom(format_args!(
                    "the key {k:?} appears twice in one object"
                )));
            }
            m.insert(k, v);
        }
        Ok(Unique(Value::Object(m)))
    }
}

/// Parses JSON text, refusing an object with a repeated key.
pub fn from_str(text: &str) -> serde_json::Result<Value> {
    serde_json::from_str::<Unique>(text).map(|u| u.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_keys_are_refused_at_any_depth() {
        assert_eq!(
            from_str(r#"{"a": [1, 2.5, {"b": null}], "c": "x"}"#).unwrap(),
            serde_json::json!({"a": [1, 2.5, {"b": null}], "c": "x"})
        );
        let e = from_str(r#"{"a": 1, "a": 2}"#).unwrap_err().to_string();
        assert!(e.contains("\"a\" appears twice"), "{e}");
        assert!(from_str(r#"{"a": [{"b": 1, "b": 1}]}"#).is_err());
        assert!(from_str("[1, 2").is_err());
        // Numbers keep their form: integers stay integers.
        assert!(from_str("12").unwrap().is_u64());
        assert!(from_str("-3").unwrap().is_i64());
    }
}
