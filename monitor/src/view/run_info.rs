//! What a live viewer is told of the run as a whole, on two JSON channels: `/run/scenario`
//! (the scenario's TOML, served to each viewer when it subscribes) and `/run/summary` (`summary.json` as the monitor writes it, served when
//! the run ends). A recording has both as metadata records instead.

use serde::Serialize;

/// `/run/scenario`'s topic.
pub const SCENARIO_TOPIC: &str = "/run/scenario";

/// `/run/summary`'s topic.
pub const SUMMARY_TOPIC: &str = "/run/summary";

/// The run's scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioMessage {
    /// Its name.
    pub name: String,
    /// The whole scenario as TOML (what `scenario.toml` of the run directory holds).
    pub toml: String,
}

/// The run's summary: `summary.json`'s fields.
#[derive(Debug, Clone, Serialize)]
#[serde(transparent)]
pub struct SummaryMessage(pub serde_json::Value);

const SCENARIO_SCHEMA: &str = r#"{
  "title": "enclose.Scenario",
  "description": "The run's scenario: its name and the whole scenario as TOML",
  "type": "object",
  "properties": {"name": {"type": "string"}, "toml": {"type": "string"}},
  "required": ["name", "toml"]
}"#;

const SUMMARY_SCHEMA: &str = r#"{
  "title": "enclose.Summary",
  "description": "summary.json of the run, served when it ends: verdict, counts of every check over every step, extremes, faults",
  "type": "object",
  "properties": {"verdict": {"type": "string"}, "steps": {"type": "integer"}, "frames_seen": {"type": "integer"}},
  "required": ["verdict", "steps", "frames_seen"]
}"#;

json_message!(ScenarioMessage, "enclose.Scenario", SCENARIO_SCHEMA);
json_message!(SummaryMessage, "enclose.Summary", SUMMARY_SCHEMA);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schemas_are_json_and_name_what_the_messages_carry() {
        for (schema, message) in [
            (SCENARIO_SCHEMA, serde_json::to_value(ScenarioMessage { name: "n".into(), toml: "step = 1".into() }).unwrap()),
            (
                SUMMARY_SCHEMA,
                serde_json::to_value(
                    crate::summary::SummaryBuilder::default()
                        .build(&enclose_truth::scenario::paper_section4(), &enclose_truth::world_to_monitor::RunReport::default()),
                )
                .unwrap(),
            ),
        ] {
            let schema: serde_json::Value = serde_json::from_str(schema).unwrap();
            for r in schema["required"].as_array().unwrap() {
                assert!(message.get(r.as_str().unwrap()).is_some(), "{r} missing from {message}");
            }
        }
    }
}
