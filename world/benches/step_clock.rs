//! What the timing of every step costs the world per step (`cargo bench -p enclose-world
//! --bench step_clock`): the clock calls of one distributed step (every hop, five
//! stamped commands), of one in-process step (the whole step only), and with timing off.
//! `scripts/timing.sh` sets these against the measured step.

use criterion::{criterion_group, criterion_main, Criterion};
use enclose_common::msg::agent_to_world::Command;
use enclose_world::hops::{Detail, Hop, StepClock};
use std::hint::black_box;

fn stamped_commands() -> Vec<Option<Command>> {
    (1..=5u32)
        .map(|robot| {
            Some(Command {
                version: enclose_common::msg::PROTOCOL_VERSION,
                robot,
                step: 0,
                sent_ns: enclose_common::logging::wall_ns(),
                v: 0.0,
                omega: 0.0,
                start_by: u64::MAX - 1,
                valid_until: u64::MAX,
                diagnostics: Default::default(),
                brake: 0,
                reserved: 0,
            })
        })
        .collect()
}

/// The calls the lockstep loop makes on a control step.
fn one_step(clock: &mut StepClock, commands: &[Option<Command>]) {
    clock.start_step();
    clock.lap(Hop::Sense);
    clock.lap(Hop::ReadingsOut);
    clock.lap(Hop::RoundTrip);
    clock.command_ages(commands);
    clock.lap(Hop::Checks);
    clock.lap(Hop::FrameOut);
    clock.lap(Hop::Integrate);
    clock.end_step();
}

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir();
    let commands = stamped_commands();
    let mut g = c.benchmark_group("step_clock");
    for (name, mut clock) in [
        ("every hop (distributed)", StepClock::new(&dir, Detail::Hops)),
        ("whole step (in-process)", StepClock::new(&dir, Detail::Steps)),
        ("off", StepClock::off()),
    ] {
        g.bench_function(name, |b| b.iter(|| one_step(black_box(&mut clock), black_box(&commands))));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
