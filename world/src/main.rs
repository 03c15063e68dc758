use anyhow::Context;
use enclose_common::scenario::{paper_section4, Scenario};
use enclose_world::inprocess::InProcessLink;
use enclose_world::World;
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let mut s = paper_section4();
    if let Some(d) = args.get(1) { s.duration = d.parse()?; }
    let dir = std::path::PathBuf::from(args.get(2).cloned().unwrap_or("/tmp/run-inproc".into()));
    let monitor = enclose_monitor::Monitor::create(&dir, &s, Default::default()).context("monitor")?;
    let mut link = InProcessLink::new(&s, monitor);
    let mut world = World::new(s);
    let r = enclose_world::lockstep::run(&mut world, &mut link, "in-process", 0)?;
    println!("{r:?}");
    let _ = Scenario::from_toml_str("", "x");
    Ok(())
}
