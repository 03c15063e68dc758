//! A Foxglove layout for a run's channels (`foxglove-layout.json`, written beside
//! `run.mcap` and, live, beside `live.addr`): in Foxglove, `Layouts > Import from file`.
//!
//! It holds, in Foxglove's layout format (`configById` for the panels' settings, a
//! mosaic tree in `layout`), a 3D panel of `/scene` in frame `world`, four plots of
//! `/robot/<I>/state` fields (the distance error with its bounds (6), the angle error in
//! its funnel (14), the clearances to robots and obstacles, and the applied inputs) and
//! a Log panel of `/events`. Plots name at most [`PLOTTED`] robots (a hundred lines read
//! as none); any other field is one click away in the panel's settings.

use super::channels::robot_topic;
use enclose_common::RobotId;
use enclose_truth::scenario::Scenario;
use serde_json::{json, Value};

/// The layout's file name in a run directory.
pub const LAYOUT_FILE: &str = "foxglove-layout.json";

/// The most robots a plot draws a line for.
pub const PLOTTED: usize = 8;

/// One line of a plot: `field` of robot `i`'s state.
fn line(i: RobotId, field: &str) -> Value {
    json!({ "value": format!("{}.{field}", robot_topic(i)), "enabled": true, "timestampMethod": "receiveTime", "label": format!("{field} {i}") })
}

/// A plot panel's settings: `title`, and its lines.
fn plot(title: &str, paths: Vec<Value>) -> Value {
    json!({
        "title": title,
        "foxglove.panelTitle": title,
        "paths": paths,
        "showXAxisLabels": true,
        "showYAxisLabels": true,
        "showLegend": true,
        "legendDisplay": "floating",
        "isSynced": true,
        "xAxisVal": "timestamp",
    })
}

/// The layout for a run of `scenario`.
pub fn layout(scenario: &Scenario) -> Value {
    let shown: Vec<RobotId> = RobotId::all(scenario.robot_count().min(PLOTTED)).collect();
    let leader = scenario.leader_id();
    let of = |fields: &[&str], robots: &[RobotId]| robots.iter().flat_map(|&i| fields.iter().map(move |f| line(i, f))).collect::<Vec<_>>();
    let followers: Vec<RobotId> = shown.iter().copied().filter(|&i| i != leader).collect();
    let first = shown[0];
    let mut distance = of(&["e_rho"], &shown);
    distance.extend(of(&["e_rho_lo", "e_rho_hi"], &[first]));
    let mut angle = of(&["e_alpha"], &followers);
    if let Some(&f) = followers.first() {
        angle.extend(of(&["funnel_lo", "funnel_hi"], &[f]));
    }
    let mut clearance = of(&["clearance_robots"], &shown);
    if !scenario.obstacles.is_empty() {
        clearance.extend(of(&["clearance_obstacles"], &shown));
    }
    let which = if scenario.robot_count() > PLOTTED { format!(" (robots 1-{PLOTTED})") } else { String::new() };
    json!({
        "configById": {
            "3D!scene": {
                "followTf": "world",
                "topics": { "/scene": { "visible": true } },
                "layers": { "grid": { "layerId": "foxglove.Grid", "visible": true, "frameId": "world", "size": 100, "divisions": 20 } },
            },
            "Plot!distance": plot(&format!("e_rho (7) and the bounds of (6), m{which}"), distance),
            "Plot!angle": plot(&format!("e_alpha (12) and the funnel (14), rad{which}"), angle),
            "Plot!clearance": plot(&format!("clearances to the nearest disc, m{which}"), clearance),
            "Plot!inputs": plot(&format!("applied v (m/s) and omega (rad/s) of robot {first}"), of(&["v", "omega"], &[first])),
            "RosOut!events": { "topicToRender": "/events", "searchTerms": [], "minLogLevel": 1 },
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1 },
        "layout": {
            "direction": "row",
            "first": { "direction": "column", "first": "3D!scene", "second": "RosOut!events", "splitPercentage": 75 },
            "second": {
                "direction": "column",
                "first": { "direction": "column", "first": "Plot!distance", "second": "Plot!angle" },
                "second": { "direction": "column", "first": "Plot!clearance", "second": "Plot!inputs" },
            },
            "splitPercentage": 55,
        },
    })
}

/// Writes the layout of `scenario` into `dir` as [`LAYOUT_FILE`].
pub fn write(dir: &std::path::Path, scenario: &Scenario) -> std::io::Result<std::path::PathBuf> {
    let path = dir.join(LAYOUT_FILE);
    let text = serde_json::to_string_pretty(&layout(scenario)).map_err(std::io::Error::other)?;
    enclose_common::files::write_atomically(&path, format!("{text}\n").as_bytes())?;
    Ok(path)
}

/// Every panel named by the mosaic tree `node`.
pub fn panels(node: &Value) -> Vec<String> {
    match node {
        Value::String(s) => vec![s.clone()],
        Value::Object(m) => ["first", "second"].iter().filter_map(|k| m.get(*k)).flat_map(panels).collect(),
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every panel of the tree has settings and every setting a panel; every plotted
    /// line names a robot of the run and a field of the state schema.
    #[test]
    fn the_layout_names_only_what_the_run_has() {
        let schema: Value = serde_json::from_slice(&super::super::signals::schema_text()).unwrap();
        let props = schema["properties"].as_object().unwrap();
        for n in [3, 5, 12] {
            let s = enclose_truth::scenario::ring_scenario(n);
            let l = layout(&s);
            let mut tree = panels(&l["layout"]);
            let mut ids: Vec<String> = l["configById"].as_object().unwrap().keys().cloned().collect();
            tree.sort();
            ids.sort();
            assert_eq!(tree, ids);
            let mut lines = 0;
            for (id, config) in l["configById"].as_object().unwrap() {
                for p in config["paths"].as_array().into_iter().flatten() {
                    let path = p["value"].as_str().unwrap();
                    let (topic, field) = path.split_once(".").unwrap();
                    let i: usize = topic.trim_start_matches("/robot/").trim_end_matches("/state").parse().unwrap();
                    assert!((1..=n.min(PLOTTED)).contains(&i), "{id}: {path}");
                    assert!(props.contains_key(field), "{id}: {field} is not a state field");
                    lines += 1;
                }
            }
            assert!(lines >= n.min(PLOTTED) * 3, "{lines} lines for {n} robots");
        }
    }
}
