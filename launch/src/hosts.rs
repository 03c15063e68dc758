//! `--hosts FILE`: which robots' agents run on which other computer, and how to start a
//! program there. The world, the monitor and every robot not listed run here; each host
//! gets an `enclose-bridge --side agents`, and this host one `--side world` bridge for
//! all of them (Zenoh between them; see docs/guide/hosts.md, "Agents on other computers").
//!
//! ```toml
//! [world]
//! zenoh = "zenoh-world.json5"          # this host's bridge (paths: from this file's folder)
//!
//! [[host]]
//! name = "b"
//! robots = [4, 5]
//! exec = ["ssh", "-tt", "robot-b"]     # the command prefix that runs a program there
//! zenoh = "zenoh-agents.json5"         # checked here, read there at the same path
//! # bins = "/opt/enclose/bin"          # where the binaries are there, as given (default: as here)
//! # run_dir = "/var/log/enclose"       # its logs there, as given (default: this run's directory)
//! # ipc_domain = "b"                   # a host simulated on this machine: its own iceoryx2 files
//! # credentials = "/etc/enclose/creds" # its ca.pem, b.pem, b.key there (see below)
//! ```
//!
//! The links between hosts run over QUIC with mutual TLS and access control (`enclose_bridge::
//! secure`). Without `credentials` the launcher makes a set per run in the run directory
//! (`credentials/`), which every bridge reads at that path: right for hosts simulated on
//! this machine or in its network namespaces. Real hosts get theirs once, from
//! `enclose-launch --make-credentials DIR --hosts FILE`, copied to each host, and named
//! here: `[world] credentials` (a directory here with ca.pem, world.pem, world.key) and
//! each host's (a directory there with ca.pem, NAME.pem, NAME.key). Either every host
//! names its credentials or none does.
//!
//! With ssh, `-tt` gives the remote program a terminal, so that when the launcher kills
//! the local ssh (a kill of the chaos schedule, the end of the run) the remote program
//! gets SIGHUP and ends too; the arguments after an ssh prefix are shell-quoted, as the
//! remote shell reads them.

use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    world: WorldHostFile,
    #[serde(rename = "host", default)]
    hosts: Vec<HostFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldHostFile {
    zenoh: PathBuf,
    credentials: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HostFile {
    name: String,
    robots: Vec<usize>,
    #[serde(default)]
    exec: Vec<String>,
    zenoh: PathBuf,
    bins: Option<PathBuf>,
    run_dir: Option<PathBuf>,
    ipc_domain: Option<String>,
    credentials: Option<PathBuf>,
}

/// A host of agents.
#[derive(Debug, Clone, PartialEq)]
pub struct Host {
    pub name: String,
    pub robots: Vec<usize>,
    /// Command prefix that runs a program there (empty: on this machine).
    pub exec: Vec<String>,
    pub zenoh: PathBuf,
    pub bins: Option<PathBuf>,
    pub run_dir: Option<PathBuf>,
    pub ipc_domain: Option<String>,
    /// Its credentials, a directory there (None: the run's own, see the module's doc).
    pub credentials: Option<PathBuf>,
}

/// Where a run's processes go.
#[derive(Debug, Clone, PartialEq)]
pub struct Hosts {
    /// The Zenoh configuration of this host's bridge.
    pub world_zenoh: PathBuf,
    /// This host's credentials, a directory here (None: the run's own).
    pub world_credentials: Option<PathBuf>,
    pub hosts: Vec<Host>,
}

impl Hosts {
    /// Reads and checks `path` for a scenario of `robots` robots; the error names the file,
    /// the field and what is wrong.
    pub fn load(path: &Path, robots: usize) -> Result<Hosts, String> {
        let file = read(path)?;
        let base = path.canonicalize().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."));
        let base = base.as_path();
        let here = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { base.join(p) };
        let bad = |m: String| format!("--hosts {}: {m}", path.display());
        let existing = |field: &str, p: PathBuf| {
            if p.is_file() {
                Ok(p)
            } else {
                Err(bad(format!("{field} = {:?}: no such file", p.display())))
            }
        };
        if file.hosts.is_empty() {
            return Err(bad("no [[host]]: name at least one host of agents (without --hosts every agent runs here)".into()));
        }
        let world_zenoh = existing("world.zenoh", here(&file.world.zenoh))?;
        let mut taken: Vec<Option<String>> = vec![None; robots + 1];
        let mut hosts = Vec::new();
        for h in file.hosts {
            let at = format!("host {:?}", h.name);
            enclose_bus::check_host_name(&h.name).map_err(bad)?;
            if hosts.iter().any(|o: &Host| o.name == h.name) {
                return Err(bad(format!("{at} is named twice")));
            }
            if h.robots.is_empty() {
                return Err(bad(format!("{at}: robots = []: list the robots whose agents run there")));
            }
            for (k, &r) in h.robots.iter().enumerate() {
                if h.robots[..k].contains(&r) {
                    return Err(bad(format!("{at}: robot {r} is listed twice")));
                }
                if r == 0 || r > robots {
                    return Err(bad(format!("{at}: robot {r} is not in the scenario (robots 1 to {robots})")));
                }
                if let Some(other) = taken[r].replace(h.name.clone()) {
                    return Err(bad(format!("{at}: robot {r} is on host {other:?} too: one agent a robot")));
                }
            }
            if let Some(d) = &h.ipc_domain {
                enclose_bus::check_domain(d).map_err(|e| bad(format!("{at}: ipc_domain: {e}")))?;
            }
            if h.exec.is_empty() && h.ipc_domain.is_none() {
                return Err(bad(format!(
                    "{at}: without exec its programs run on this machine, where they would share the world's iceoryx2 services: give it an exec prefix (ssh, ip netns exec) or an ipc_domain"
                )));
            }
            if h.exec.first().is_some_and(|p| p.is_empty()) {
                return Err(bad(format!("{at}: exec starts with an empty program")));
            }
            let zenoh = existing(&format!("{at}: zenoh"), here(&h.zenoh))?;
            if h.credentials.is_some() != file.world.credentials.is_some() {
                return Err(bad(format!(
                    "{at}: credentials {}given while [world] credentials {}: either every host names its credentials (made together by enclose-launch --make-credentials) or none does (the launcher then makes them per run)",
                    if h.credentials.is_some() { "" } else { "not " },
                    if file.world.credentials.is_some() { "is" } else { "is not" }
                )));
            }
            let mut robots = h.robots;
            robots.sort_unstable();
            // A host's credentials are read there: a relative path is from its bridge's
            // working directory, as given.
            hosts.push(Host {
                name: h.name,
                robots,
                exec: h.exec,
                zenoh,
                bins: h.bins,
                run_dir: h.run_dir,
                ipc_domain: h.ipc_domain,
                credentials: h.credentials,
            });
        }
        let world_credentials = match file.world.credentials {
            Some(c) => {
                let dir = here(&c);
                if let Some(missing) = ["ca.pem", "world.pem", "world.key"].into_iter().find(|f| !dir.join(f).is_file()) {
                    return Err(bad(format!(
                        "[world] credentials = {:?}: no {missing} there (make a set with enclose-launch --make-credentials)",
                        dir.display()
                    )));
                }
                Some(dir)
            }
            None => None,
        };
        Ok(Hosts { world_zenoh, world_credentials, hosts })
    }

    /// The names of the hosts of agents of the file `path`, checked (for
    /// `--make-credentials`).
    pub fn names(path: &Path) -> Result<Vec<String>, String> {
        let file = read(path)?;
        let mut names: Vec<String> = Vec::new();
        for h in file.hosts {
            enclose_bus::check_host_name(&h.name).map_err(|e| format!("--hosts {}: {e}", path.display()))?;
            if names.contains(&h.name) {
                return Err(format!("--hosts {}: host {:?} is named twice", path.display(), h.name));
            }
            names.push(h.name);
        }
        if names.is_empty() {
            return Err(format!("--hosts {}: no [[host]]: there is nobody to make credentials for", path.display()));
        }
        Ok(names)
    }

    /// The host robot `robot`'s agent runs on (None: here).
    pub fn of_robot(&self, robot: usize) -> Option<usize> {
        self.hosts.iter().position(|h| h.robots.contains(&robot))
    }

    /// Every robot whose agent runs elsewhere.
    pub fn remote_robots(&self) -> Vec<usize> {
        let mut r: Vec<usize> = self.hosts.iter().flat_map(|h| h.robots.iter().copied()).collect();
        r.sort_unstable();
        r
    }
}

fn read(path: &Path) -> Result<File, String> {
    let text =
        enclose_truth::scenario::read_text_file(path, enclose_truth::scenario::MAX_FILE_BYTES).map_err(|e| format!("--hosts {}: {e}", path.display()))?;
    toml::from_str(&text).map_err(|e| format!("--hosts {}: {e}", path.display()))
}

/// Whether a command prefix goes through a remote shell (ssh), which joins the
/// arguments into one line: they are then quoted.
pub fn through_a_shell(exec: &[String]) -> bool {
    exec.first().and_then(|p| Path::new(p).file_name()).is_some_and(|n| n == "ssh")
}

/// `arg` quoted for a POSIX shell.
pub fn shell_quote(arg: &str) -> String {
    if !arg.is_empty() && arg.chars().all(|c| c.is_ascii_alphanumeric() || "/._-=,:@".contains(c)) {
        arg.to_string()
    } else {
        format!("'{}'", arg.replace('\'', "'\\''"))
    }
}

/// A robot list as `enclose-bridge --robots` takes it.
pub fn robot_list(robots: &[usize]) -> String {
    robots.iter().map(usize::to_string).collect::<Vec<_>>().join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str, robots: usize) -> Result<Hosts, String> {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("z.json5"), "{}").unwrap();
        let p = dir.path().join("hosts.toml");
        std::fs::write(&p, text).unwrap();
        Hosts::load(&p, robots)
    }

    const GOOD: &str =
        "[world]\nzenoh = \"z.json5\"\n[[host]]\nname = \"b\"\nrobots = [5, 4]\nexec = [\"ip\", \"netns\", \"exec\", \"b\"]\nzenoh = \"z.json5\"\n";

    #[test]
    fn a_good_file_places_robots() {
        let h = load(GOOD, 5).unwrap();
        assert_eq!(h.hosts[0].robots, vec![4, 5]);
        assert_eq!((h.of_robot(4), h.of_robot(1)), (Some(0), None));
        assert_eq!(h.remote_robots(), vec![4, 5]);
        assert!(h.world_zenoh.is_absolute(), "resolved from the file's folder");
    }

    #[test]
    fn arguments_through_ssh_are_quoted_for_its_shell() {
        let ssh = |p: &str| through_a_shell(&[p.to_string(), "host".into()]);
        assert!(ssh("ssh") && ssh("/usr/bin/ssh") && !ssh("ip") && !through_a_shell(&[]));
        assert_eq!(shell_quote("/opt/enclose/bin/enclose-agent"), "/opt/enclose/bin/enclose-agent");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn bad_files_are_refused_naming_what_is_wrong() {
        let cases = [
            (GOOD.replace("[5, 4]", "[6]"), "robot 6 is not in the scenario (robots 1 to 5)"),
            (GOOD.replace("[5, 4]", "[]"), "robots = []"),
            (GOOD.replace("[5, 4]", "[4, 4]"), "robot 4 is listed twice"),
            (format!("{GOOD}[[host]]\nname = \"c\"\nrobots = [4]\nexec = [\"x\"]\nzenoh = \"z.json5\"\n"), "robot 4 is on host \"b\" too"),
            (GOOD.replace("name = \"b\"", "name = \"b/c\""), "host name \"b/c\""),
            (GOOD.replace("exec = [\"ip\", \"netns\", \"exec\", \"b\"]\n", ""), "give it an exec prefix"),
            (GOOD.replacen("zenoh = \"z.json5\"", "zenoh = \"missing.json5\"", 1), "world.zenoh = "),
            (GOOD.replace("robots =", "robot ="), "unknown field `robot`"),
            ("[world]\nzenoh = \"z.json5\"\n".to_string(), "no [[host]]"),
            (GOOD.replace("name = \"b\"", "name = \"world\""), "is the world's host's"),
            (GOOD.replace("zenoh = \"z.json5\"\n[[host]]", "zenoh = \"z.json5\"\ncredentials = \"c\"\n[[host]]"), "either every host names its credentials"),
            (format!("{GOOD}credentials = \"/etc/c\"\n"), "credentials given while [world] credentials is not"),
            (
                format!(
                    "{}credentials = \"/etc/c\"\n",
                    GOOD.replace("zenoh = \"z.json5\"\n[[host]]", "zenoh = \"z.json5\"\ncredentials = \"nowhere\"\n[[host]]")
                ),
                "no ca.pem there",
            ),
        ];
        for (text, want) in cases {
            let e = load(&text, 5).unwrap_err();
            assert!(e.contains(want) && e.contains("hosts.toml"), "{want:?} not in {e:?}");
        }
    }
}
