//! `enclose-two-hosts`: two hosts on this machine for a script, the same pair the tests of
//! agents on other computers use ([`enclose_tests::netns::TwoHosts`]): two network
//! namespaces joined by a veth pair, A at 10.231.0.1 and B at 10.231.0.2. It prints the
//! two namespaces' names on one line, then holds them until its standard input closes
//! (the script ends, however it ends) and deletes them. `scripts/bench_hosts.sh` runs it
//! as a coprocess. Needs root and iproute2's `ip`; exit 2 when the pair cannot be made.

use std::io::{BufRead, Write};
use std::process::ExitCode;

fn main() -> ExitCode {
    let hosts = match enclose_tests::netns::TwoHosts::create(0) {
        Ok(h) => h,
        Err(e) => {
            enclose_common::errln!("enclose-two-hosts: making the namespaces: {e} (needs root and iproute2)");
            return ExitCode::from(2);
        }
    };
    enclose_common::outln!("{} {}", hosts.a, hosts.b).expect("writing to stdout");
    let _ = std::io::stdout().flush();
    // Until the other end goes away: EOF, or an error reading.
    let mut line = String::new();
    while std::io::stdin().lock().read_line(&mut line).is_ok_and(|n| n > 0) {
        line.clear();
    }
    drop(hosts);
    ExitCode::SUCCESS
}
