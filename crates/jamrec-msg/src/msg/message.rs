//! [`Message`]: every message type a run emits, tagged with its topic.
//!
//! Two encodings, both lossless for finite doubles:
//! - protobuf ([`Message::encode_protobuf`], [`Message::decode_protobuf`]), the
//!   payload of MCAP channels, keyed by topic;
//! - JSON ([`Message::to_json_value`], [`Message::from_json_value`] and the
//!   `serde` impls), the record `{"topic": "/packing/state", "message": {...}}`
//!   of a JSON Lines file. Doubles are printed in shortest round-trip form and
//!   parsed exactly (`serde_json`'s `float_roundtrip`).
//!
//! Caveats of the encodings, not of this module: proto3 does not write a
//! scalar double equal to zero, so a scalar `-0.0` decodes as `0.0` (inside
//! repeated fields the sign is kept); JSON has no NaN or infinity, which
//! `serde_json` writes as `null` and which then fails to read back (the protocol
//! never records non-finite values).

use prost::Message as _;
use serde::de::Error as _;
use serde::ser::SerializeStruct as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;

use crate::record::RecordError;

use crate::msg::{
    CompressionStep, ContactChange, DisplacementField, Moduli, PackingState, RunEnd, RunHeader,
};

/// Generates [`Message`], [`TOPICS`] and the per-variant dispatch from one
/// table `Variant(Type) => "topic"`.
macro_rules! messages {
    ($($(#[$doc:meta])* $variant:ident($ty:ident) => $topic:literal,)*) => {
        /// One recorded message: the typed payload of one topic.
        #[derive(Clone, Debug, PartialEq)]
        #[allow(
            clippy::large_enum_variant,
            reason = "a ContactChange carries its two bracket states inline; messages are \
                      emitted by reference, rarely moved, and plain payloads match simply"
        )]
        pub enum Message {
            $($(#[$doc])* $variant($ty),)*
        }

        /// Every topic with the fully-qualified protobuf name of the type it
        /// carries, in the order a run first emits them.
        pub const TOPICS: [(&str, &str); 7] =
            [$(($topic, concat!("jamrec.v1.", stringify!($ty))),)*];

        impl Message {
            /// The topic (MCAP channel, JSON `"topic"`) this message is recorded on.
            #[must_use]
            pub fn topic(&self) -> &'static str {
                match self {
                    $(Self::$variant(_) => $topic,)*
                }
            }

            /// The fully-qualified protobuf name of the payload type, e.g.
            /// `jamrec.v1.PackingState`.
            #[must_use]
            pub fn type_name(&self) -> &'static str {
                match self {
                    $(Self::$variant(_) => concat!("jamrec.v1.", stringify!($ty)),)*
                }
            }

            /// The payload in protobuf wire format (without the topic).
            #[must_use]
            pub fn encode_protobuf(&self) -> Vec<u8> {
                match self {
                    $(Self::$variant(m) => m.encode_to_vec(),)*
                }
            }

            /// Decodes protobuf `bytes` as the message type that `topic` carries.
            ///
            /// # Errors
            /// [`RecordError::UnknownTopic`] for a topic not in [`TOPICS`],
            /// [`RecordError::Decode`] for bytes that are not that type.
            pub fn decode_protobuf(topic: &str, bytes: &[u8]) -> Result<Self, RecordError> {
                match topic {
                    $($topic => $ty::decode(bytes).map(Self::$variant).map_err(|source| {
                        RecordError::Decode { topic: topic.to_owned(), source }
                    }),)*
                    _ => Err(RecordError::UnknownTopic { topic: topic.to_owned() }),
                }
            }

            /// Builds the message of `topic` from the JSON `message` object.
            fn from_json_parts(topic: &str, message: Value) -> Result<Self, RecordError> {
                match topic {
                    $($topic => serde_json::from_value(message).map(Self::$variant).map_err(
                        |source| RecordError::JsonMessage {
                            topic: $topic,
                            type_name: concat!("jamrec.v1.", stringify!($ty)),
                            source,
                        },
                    ),)*
                    _ => Err(RecordError::UnknownTopic { topic: topic.to_owned() }),
                }
            }
        }

        /// `{"topic": ..., "message": {...}}`, topic first.
        impl Serialize for Message {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                let mut record = serializer.serialize_struct("Message", 2)?;
                record.serialize_field("topic", self.topic())?;
                match self {
                    $(Self::$variant(m) => record.serialize_field("message", m)?,)*
                }
                record.end()
            }
        }

        $(
            impl From<$ty> for Message {
                fn from(message: $ty) -> Self {
                    Self::$variant(message)
                }
            }
        )*
    };
}

messages! {
    /// First message of every recording (`/run/header`).
    Header(RunHeader) => "/run/header",
    /// One compression step and its minimization (`/compression/step`).
    Step(CompressionStep) => "/compression/step",
    /// An accepted, force-balanced packing (`/packing/state`).
    State(PackingState) => "/packing/state",
    /// A bracketed contact-network change (`/contacts/change`).
    Change(ContactChange) => "/contacts/change",
    /// Displacements since the previous accepted state (`/packing/displacement`).
    Displacement(DisplacementField) => "/packing/displacement",
    /// Elastic moduli of an accepted state (`/moduli`).
    Moduli(Moduli) => "/moduli",
    /// Last message of every complete recording (`/run/end`).
    End(RunEnd) => "/run/end",
}

/// The JSON record as read, before the payload is typed.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Envelope {
    topic: String,
    message: Value,
}

impl Message {
    /// The JSON record `{"topic": ..., "message": {...}}` as a value.
    ///
    /// # Errors
    /// [`RecordError::JsonEncode`] if `serde_json` refuses the payload (it does
    /// not for the generated types).
    pub fn to_json_value(&self) -> Result<Value, RecordError> {
        serde_json::to_value(self).map_err(|source| RecordError::JsonEncode {
            topic: self.topic(),
            source,
        })
    }

    /// Parses a JSON record `{"topic": ..., "message": {...}}`. Fields missing
    /// from `message` take their protobuf defaults; unknown fields in it are
    /// ignored (a newer minor version may add them).
    ///
    /// # Errors
    /// [`RecordError::JsonEnvelope`] if `value` is not such a record,
    /// [`RecordError::UnknownTopic`], or [`RecordError::JsonMessage`] if the
    /// payload does not match the topic's type.
    pub fn from_json_value(value: Value) -> Result<Self, RecordError> {
        let envelope =
            Envelope::deserialize(value).map_err(|source| RecordError::JsonEnvelope { source })?;
        Self::from_json_parts(&envelope.topic, envelope.message)
    }
}

impl<'de> Deserialize<'de> for Message {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let envelope = Envelope::deserialize(deserializer)?;
        Self::from_json_parts(&envelope.topic, envelope.message).map_err(|e| match e {
            RecordError::JsonMessage { topic, source, .. } => {
                D::Error::custom(format!("message on topic {topic}: {source}"))
            }
            other => D::Error::custom(other),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::PackingState;
    use crate::record::samples;

    #[test]
    fn topics_and_type_names_match_the_table_and_the_schema() {
        let all = samples::all();
        let seen: Vec<_> = all.iter().map(|m| (m.topic(), m.type_name())).collect();
        let mut expected = TOPICS.to_vec();
        expected.sort_unstable();
        let mut sorted = seen.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, expected, "samples cover every topic once");
        assert_eq!(seen[0], ("/run/header", "jamrec.v1.RunHeader"));
        assert_eq!(seen[6], ("/run/end", "jamrec.v1.RunEnd"));
        let fds = crate::msg::FILE_DESCRIPTOR_SET;
        for (_, name) in TOPICS {
            let short = name.trim_start_matches("jamrec.v1.").as_bytes();
            assert!(
                fds.windows(short.len()).any(|w| w == short),
                "{name} not in the schema"
            );
        }
        assert!(fds.windows(9).any(|w| w == b"jamrec.v1"));
    }

    #[test]
    fn protobuf_round_trip_is_bit_identical_for_every_type() {
        let all = samples::all();
        let mut decoded = Vec::new();
        for m in &all {
            let bytes = m.encode_protobuf();
            assert!(
                bytes.len() > 20,
                "{} encodes its non-default fields",
                m.topic()
            );
            let back = Message::decode_protobuf(m.topic(), &bytes).expect("decodes");
            assert_eq!(
                back.encode_protobuf(),
                bytes,
                "{} re-encodes identically",
                m.topic()
            );
            decoded.push(back);
        }
        assert!(samples::bit_identical(&all, &decoded));
        let Message::State(s) = &decoded[2] else {
            panic!("third sample is a state")
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&s.positions), bits(&samples::AWKWARD));
        assert_eq!(s.positions[3].to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn protobuf_keeps_non_finite_bits_but_drops_a_scalar_negative_zero() {
        let odd = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0];
        let state = PackingState {
            pressure: f64::NAN,
            positions: odd.to_vec(),
            strain: -0.0,
            ..Default::default()
        };
        let back =
            Message::decode_protobuf("/packing/state", &Message::from(state).encode_protobuf());
        let Ok(Message::State(back)) = back else {
            panic!("decodes as a state: {back:?}")
        };
        assert!(back.pressure.is_nan());
        let bits: Vec<_> = back.positions.iter().map(|x| x.to_bits()).collect();
        assert_eq!(bits, odd.map(f64::to_bits));
        assert_eq!(
            back.strain.to_bits(),
            0.0f64.to_bits(),
            "proto3 implicit presence"
        );
    }

    #[test]
    fn decode_errors_name_the_topic() {
        let e = Message::decode_protobuf("/nope", &[])
            .err()
            .map(|e| e.to_string());
        assert_eq!(e.as_deref(), Some("unknown topic \"/nope\""));
        let e = Message::decode_protobuf("/moduli", &[0x0a, 0xff]).err();
        assert!(
            matches!(&e, Some(RecordError::Decode { topic, .. }) if topic == "/moduli"),
            "{e:?}"
        );
    }

    #[test]
    fn json_round_trip_is_bit_identical_for_every_type() {
        let all = samples::all();
        let mut back = Vec::new();
        for m in &all {
            let text = serde_json::to_string(m).expect("serializes");
            let prefix = format!("{{\"topic\":\"{}\",\"message\":{{", m.topic());
            assert!(text.starts_with(&prefix), "{text}");
            let via_value = Message::from_json_value(m.to_json_value().expect("to value"));
            assert_eq!(via_value.as_ref().ok(), Some(m));
            back.push(serde_json::from_str::<Message>(&text).expect("parses"));
        }
        assert!(samples::bit_identical(&all, &back));
    }

    #[test]
    fn json_defaults_missing_fields_and_rejects_bad_records() {
        let v = serde_json::json!({"topic": "/run/end", "message": {"n_steps": 5}});
        let Ok(Message::End(end)) = Message::from_json_value(v) else {
            panic!("a run end")
        };
        assert_eq!((end.n_steps, end.status, end.message.as_str()), (5, 0, ""));
        let v = serde_json::json!({"topic": "/x", "message": {}});
        assert!(
            matches!(Message::from_json_value(v), Err(RecordError::UnknownTopic { topic }) if topic == "/x")
        );
        let v = serde_json::json!({"message": {}});
        assert!(matches!(
            Message::from_json_value(v),
            Err(RecordError::JsonEnvelope { .. })
        ));
        let v = serde_json::json!({"topic": "/moduli", "message": {"g": "big"}});
        let e = Message::from_json_value(v).err();
        assert!(matches!(
            e,
            Some(RecordError::JsonMessage {
                type_name: "jamrec.v1.Moduli",
                ..
            })
        ));
    }
}
