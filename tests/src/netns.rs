//! Two hosts on this machine for the tests of agents on other computers: two network
//! namespaces joined by a veth pair (10.231.0.1 and .2), nothing else routed. They are
//! deleted when the value is dropped, on a failed assertion too; namespaces left by a
//! test process that was killed outright are deleted by the next one that starts.
//!
//! Needs root and iproute2's `ip` (scripts/test.sh installs it where it is missing).

use std::path::{Path, PathBuf};
use std::process::Command;

/// The world's host's address on the link.
pub const ADDRESS_A: &str = "10.231.0.1";
/// The host of agents' address on the link.
pub const ADDRESS_B: &str = "10.231.0.2";

const PREFIX: &str = "enc";

/// Two network namespaces joined by a veth pair.
pub struct TwoHosts {
    pub a: String,
    pub b: String,
    /// The veth end in `a`.
    pub link_a: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("running ip {}: {e} (is iproute2 installed?)", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

/// Deletes the namespaces of test processes that are gone.
fn remove_stale() {
    let Ok(out) = Command::new("ip").args(["netns", "list"]).output() else { return };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or("");
        let Some(pid) = name.strip_prefix(&format!("{PREFIX}-")).and_then(|r| r.split('-').next()).and_then(|p| p.parse::<i32>().ok()) else {
            continue;
        };
        if !std::path::Path::new(&format!("/proc/{pid}")).exists() {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

impl TwoHosts {
    /// Creates the pair for test `k` of this process.
    pub fn create(k: u32) -> Result<TwoHosts, String> {
        remove_stale();
        let pid = std::process::id();
        let hosts = TwoHosts { a: format!("{PREFIX}-{pid}-{k}-a"), b: format!("{PREFIX}-{pid}-{k}-b"), link_a: format!("e{:x}{k}a", pid % 0xfffff) };
        let link_b = format!("e{:x}{k}b", pid % 0xfffff);
        let set_up = || -> Result<(), String> {
            ip(&["netns", "add", &hosts.a])?;
            ip(&["netns", "add", &hosts.b])?;
            ip(&["link", "add", &hosts.link_a, "netns", &hosts.a, "type", "veth", "peer", "name", &link_b, "netns", &hosts.b])?;
            for (ns, link, addr) in [(&hosts.a, &hosts.link_a, ADDRESS_A), (&hosts.b, &link_b, ADDRESS_B)] {
                ip(&["-n", ns, "addr", "add", &format!("{addr}/30"), "dev", link])?;
                ip(&["-n", ns, "link", "set", link, "up"])?;
                ip(&["-n", ns, "link", "set", "lo", "up"])?;
            }
            Ok(())
        };
        set_up().map(|()| hosts)
    }

    /// The command prefix that runs a program on host `ns`.
    pub fn exec(ns: &str) -> Vec<String> {
        ["ip", "netns", "exec", ns].map(String::from).to_vec()
    }

    /// Takes the link down (a cut cable) or up again, on the world's side.
    pub fn set_link(&self, up: bool) -> Result<(), String> {
        ip(&["-n", &self.a, "link", "set", &self.link_a, if up { "up" } else { "down" }])
    }

    /// Bytes sent on the world's end of the link so far (not packets: when the machine is
    /// busy, Linux's TCP autocorking merges small writes into one segment).
    pub fn bytes_sent_a(&self) -> u64 {
        let out = Command::new("ip").args(["netns", "exec", &self.a, "cat", &format!("/sys/class/net/{}/statistics/tx_bytes", self.link_a)]).output();
        out.ok().and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok()).unwrap_or(0)
    }
}

/// The repository's Zenoh configurations with the link's address in them, and a hosts
/// file in `dir` putting `robots` on host `b` (IPC domain "b"), whose programs start
/// through the command prefix `exec`.
pub fn hosts_file(dir: &Path, robots: &[usize], exec: &[String]) -> PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let read = |f: &str| std::fs::read_to_string(repo.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    let (world, agents) = (read("config/zenoh/world-host.json5"), read("config/zenoh/agent-host.json5"));
    assert!(world.contains("tcp/0.0.0.0:7447") && agents.contains("tcp/WORLD-HOST:7447"), "the templates' endpoints");
    std::fs::write(dir.join("zenoh-a.json5"), world.replace("0.0.0.0", ADDRESS_A)).unwrap();
    std::fs::write(dir.join("zenoh-b.json5"), agents.replace("WORLD-HOST", ADDRESS_A)).unwrap();
    let exec: Vec<String> = exec.iter().map(|a| format!("{a:?}")).collect();
    let text = format!(
        "[world]\nzenoh = \"zenoh-a.json5\"\n\n[[host]]\nname = \"b\"\nrobots = {robots:?}\nexec = [{}]\nipc_domain = \"b\"\nzenoh = \"zenoh-b.json5\"\n",
        exec.join(", ")
    );
    let path = dir.join("hosts.toml");
    std::fs::write(&path, text).unwrap();
    path
}

impl Drop for TwoHosts {
    /// Deleting a namespace deletes its end of the veth pair, and so the pair.
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.a]);
        let _ = ip(&["netns", "del", &self.b]);
    }
}
