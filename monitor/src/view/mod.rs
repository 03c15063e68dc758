//! A run in the tools robotics people use: the same Foxglove channels written to an MCAP
//! file after the run ([`export`]) or served live over Foxglove's WebSocket protocol while
//! it goes ([`live`]).
//!
//! Channels, each message stamped with its simulated time:
//! - `/scene` (`foxglove.SceneUpdate`, protobuf): robots, target, obstacles, ranges, links;
//! - `/robot/<I>/state` (`enclose.RobotState`, JSON with a JSON schema): every signal of
//!   robot I (errors, funnel bounds, margins of (6), (11), (14), (18), inputs, status);
//! - `/tf` (`foxglove.FrameTransforms`): a frame per robot and the target;
//! - `/events` (`foxglove.Log`): world restarts, outages, faults of the chaos schedule,
//!   dropped messages;
//! - live only, `/run/scenario` and `/run/summary` ([`run_info`]).
//!
//! Each is stamped on a [`scene::Timeline`] (simulated time from the Unix epoch, or from
//! the run's wall-clock start), and [`layout`] writes a Foxglove layout of them.

/// Implements `foxglove::Encode` for `$ty` as a JSON message (serde) with the JSON schema
/// `$schema` (a `&str`) under the name `$name`: how the channels of our own types go out.
macro_rules! json_message {
    ($ty:ty, $name:literal, $schema:expr) => {
        impl foxglove::Encode for $ty {
            type Error = serde_json::Error;

            fn get_schema() -> Option<foxglove::Schema> {
                Some(foxglove::Schema::new($name, "jsonschema", $schema.as_bytes()))
            }

            fn get_message_encoding() -> String {
                "json".to_string()
            }

            fn encode(&self, buf: &mut impl foxglove::bytes::BufMut) -> Result<(), Self::Error> {
                use foxglove::bytes::BufMut;
                serde_json::to_writer((&mut *buf).writer(), self)
            }
        }
    };
}

pub mod channels;
pub mod export;
pub mod layout;
pub mod live;
pub mod run_info;
pub mod scene;
pub mod signals;
