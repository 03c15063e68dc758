//! The one encode/decode pair for variable-size messages (bincode, standard config).

use serde::{de::DeserializeOwned, Serialize};

/// Why a payload could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("cannot encode {what}: {message}")]
    Encode { what: &'static str, message: String },
    #[error("cannot decode {what}: {message}")]
    Decode { what: &'static str, message: String },
    #[error("cannot decode {what}: {extra} trailing byte(s) after the message")]
    TrailingBytes { what: &'static str, extra: usize },
}

/// Encodes `value`; `what` names the message in errors.
pub fn encode<T: Serialize>(what: &'static str, value: &T) -> Result<Vec<u8>, CodecError> {
    bincode::serde::encode_to_vec(value, bincode::config::standard()).map_err(|e| CodecError::Encode { what, message: e.to_string() })
}

/// Decodes a `T` that must fill `bytes` exactly.
pub fn decode<T: DeserializeOwned>(what: &'static str, bytes: &[u8]) -> Result<T, CodecError> {
    let (value, used) =
        bincode::serde::decode_from_slice(bytes, bincode::config::standard()).map_err(|e| CodecError::Decode { what, message: e.to_string() })?;
    if used != bytes.len() {
        return Err(CodecError::TrailingBytes { what, extra: bytes.len() - used });
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_trailing_bytes() {
        let v = (3u32, "abc".to_string(), vec![1.5f64]);
        let mut b = encode("test", &v).unwrap();
        assert_eq!(decode::<(u32, String, Vec<f64>)>("test", &b).unwrap(), v);
        b.push(0);
        assert!(matches!(decode::<(u32, String, Vec<f64>)>("test", &b), Err(CodecError::TrailingBytes { extra: 1, .. })));
        assert!(decode::<(u32, String, Vec<f64>)>("test", &b[..3]).is_err());
    }
}
