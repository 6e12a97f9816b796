//! How request fields read JSON, in the terms of JSON Schema, so that what
//! the OpenAPI document allows is what the server accepts: an `integer` may
//! be written `3.0`; a field that may be left out but not set to `null`
//! refuses `null`; a field where `null` means "turn off" keeps it apart
//! from "not given".

use serde::de::Error;
use serde::{Deserialize, Deserializer};

fn exact<E: Error, T: TryFrom<u64>>(v: f64) -> Result<T, E> {
    // 2^53: every integer below it is exact as a JSON number.
    if v.fract() == 0.0 && (0.0..=9_007_199_254_740_992.0).contains(&v) {
        T::try_from(v as u64).map_err(|_| E::custom(format!("{v} is out of range")))
    } else {
        Err(E::custom(format!("expected a non-negative integer, got {v}")))
    }
}

/// A non-negative integer (`3` and `3.0` alike).
pub fn whole<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<T, D::Error> {
    exact(f64::deserialize(d)?)
}

/// An optional non-negative integer (`3` and `3.0` alike; `null`: not given).
pub fn integer<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Option<T>, D::Error> {
    Option::<f64>::deserialize(d)?.map(exact).transpose()
}

/// Non-negative integers (`3` and `3.0` alike).
pub fn integers<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Vec<T>, D::Error> {
    Vec::<f64>::deserialize(d)?.into_iter().map(exact).collect()
}

/// A field that may be left out, but not `null`.
pub fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// A non-negative integer that may be left out, but not `null`.
pub fn present_integer<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Option<T>, D::Error> {
    exact(f64::deserialize(d)?).map(Some)
}

/// Left out: `None`; `null`: `Some(None)`; a value: `Some(Some(v))`.
pub fn nullable<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<Option<T>>, D::Error> {
    Option::<T>::deserialize(d).map(Some)
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Fields {
        #[serde(default, deserialize_with = "super::integer")]
        id: Option<u32>,
        #[serde(default, deserialize_with = "super::present")]
        law: Option<String>,
        #[serde(default, deserialize_with = "super::nullable")]
        off: Option<Option<u8>>,
        #[serde(default, deserialize_with = "super::integers")]
        ids: Vec<u64>,
    }

    fn parse(json: &str) -> Result<Fields, String> {
        serde_json::from_str(json).map_err(|e| e.to_string())
    }

    #[test]
    fn integers_read_as_json_schema_means_them() {
        assert_eq!(parse(r#"{"id": 3.0, "ids": [1, 2.0]}"#).unwrap().id, Some(3));
        assert_eq!(parse(r#"{"ids": [1, 2.0]}"#).unwrap().ids, [1, 2]);
        assert!(parse(r#"{"id": 3.5}"#).unwrap_err().contains("non-negative integer"));
        assert!(parse(r#"{"id": -1}"#).is_err());
        assert!(parse(r#"{"id": 5000000000}"#).unwrap_err().contains("out of range"));
        assert_eq!(parse(r#"{"id": null}"#).unwrap().id, None);
    }

    #[test]
    fn null_is_refused_where_it_means_nothing_and_kept_where_it_means_off() {
        assert!(parse(r#"{"law": null}"#).is_err());
        assert_eq!(parse(r#"{"law": "paper"}"#).unwrap().law.as_deref(), Some("paper"));
        assert_eq!(parse("{}").unwrap().law, None);
        assert_eq!(parse(r#"{"off": null}"#).unwrap().off, Some(None));
        assert_eq!(parse(r#"{"off": 1}"#).unwrap().off, Some(Some(1)));
        assert_eq!(parse("{}").unwrap().off, None);
    }
}
