//! Links between hosts that only the run's hosts can use: QUIC with mutual TLS and the
//! run's credentials, and Zenoh's access control on top, so that each host may say only what is
//! its own to say.
//!
//! **Credentials** ([`Credentials`]): a directory with the run's certificate authority
//! (`ca.pem`) and this host's certificate and key (`NAME.pem`, `NAME.key`), the
//! certificate's common name being the host's name (`world` for the world's host). The
//! launcher makes a set per run (`enclose-launch --make-credentials` makes one to copy to
//! real hosts). Every Zenoh endpoint of the bridge's configuration becomes a QUIC one
//! (`tcp/` turns into `quic/`, same address and port, over UDP) and both sides present
//! their certificate: a peer without one signed by the run's authority cannot open a link,
//! so it hears nothing and says nothing.
//!
//! QUIC rather than Zenoh's `tls/` link: in Zenoh 1.10 that link reads and writes one
//! rustls stream from two tasks without a lock (eclipse-zenoh/zenoh#2557); under the
//! lockstep's traffic its writes failed with "handshake not complete" every few seconds
//! and the link was re-opened, stalling steps for seconds. QUIC's streams are quinn's,
//! and carry the same certificates.
//!
//! The side that accepts a link checks the other's certificate against the run's authority
//! only. The side that opens one (the one with `connect` endpoints) checks the server's
//! against the run's authority *and* the public authorities Zenoh adds, without checking
//! its name (hosts are reached by address): it could open a link to a server with a public
//! certificate at that address, and the access control below would still refuse anything
//! that server says, since its certificate's common name is not a host of the run.
//!
//! **Access control** ([`Acl`]): everything is denied but, for each host of agents `H`
//! serving robots `R`:
//!
//! - from `H` to the world's host: puts on `a2w/<r>` for `r` in `R` (its robots' commands)
//!   and on `hosts/H` (its heartbeat);
//! - from the world's host to `H`: puts on `w2a/<r>` for `r` in `R` (its robots' briefs,
//!   readings and the run's end: another host's robots are not heard there) and on
//!   `clock/H` (the answers to its heartbeats);
//! - declarations of subscribers within the run's keys, both ways (they carry no data;
//!   without them Zenoh routes nothing).
//!
//! A host of agents applies the same rules to the world's host, from its side.

use anyhow::{bail, Context};
use enclose_common::RobotId;
use std::path::{Path, PathBuf};

/// This host's credentials: a directory with `ca.pem`, `NAME.pem` and `NAME.key`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Credentials {
    pub dir: PathBuf,
    /// The host's name: the common name of its certificate (`world` on the world's host).
    pub name: String,
}

/// The common name of the world's host's certificate.
pub const WORLD: &str = enclose_bus::WORLD_HOST;

impl Credentials {
    /// The run's certificate authority.
    pub fn authority(&self) -> PathBuf {
        self.dir.join("ca.pem")
    }
    pub fn certificate(&self) -> PathBuf {
        self.dir.join(format!("{}.pem", self.name))
    }
    pub fn key(&self) -> PathBuf {
        self.dir.join(format!("{}.key", self.name))
    }

    /// The three files, each checked to exist (the error names the one missing).
    fn files(&self) -> anyhow::Result<[PathBuf; 3]> {
        let files = [self.authority(), self.certificate(), self.key()];
        for f in &files {
            if !f.is_file() {
                bail!("credentials of host {:?}: {} does not exist (a directory with ca.pem, {1}.pem and {1}.key is needed)", self.name, f.display());
            }
        }
        Ok(files)
    }
}

/// A host of agents and the robots it serves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Peer {
    pub name: String,
    pub robots: Vec<RobotId>,
}

/// Who may say what: the run, and the hosts of agents this bridge talks to (on a host of
/// agents: itself, whose rules it applies to what the world's host sends it).
#[derive(Debug, Clone)]
pub struct Acl<'a> {
    pub run: &'a str,
    /// On the world's host: every host of agents; on a host of agents: itself.
    pub hosts: &'a [Peer],
    /// Whether this is the world's host.
    pub world: bool,
}

impl Acl<'_> {
    /// The `access_control` table of Zenoh's configuration (JSON).
    pub fn json(&self) -> serde_json::Value {
        use serde_json::json;
        let key = |tail: String| format!("enclose/{}/{tail}", self.run);
        let (mut rules, mut subjects, mut policies) = (Vec::new(), Vec::new(), Vec::new());
        rules.push(json!({
            "id": "declarations",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": ["declare_subscriber"],
            "key_exprs": [key("**".into())],
        }));
        for h in self.hosts {
            let mut up: Vec<String> = h.robots.iter().map(|r| key(format!("a2w/{r}"))).collect();
            up.push(key(format!("hosts/{}", h.name)));
            let mut down: Vec<String> = h.robots.iter().map(|r| key(format!("w2a/{r}"))).collect();
            down.push(key(format!("clock/{}", h.name)));
            // On the world's host the subject is the host of agents; on the host, the world.
            let (subject, from_them, to_them) = if self.world { (h.name.clone(), up, down) } else { (WORLD.to_string(), down, up) };
            let id = format!("host-{}", h.name);
            rules.push(json!({ "id": format!("{id}-in"), "permission": "allow", "flows": ["ingress"], "messages": ["put"], "key_exprs": from_them }));
            rules.push(json!({ "id": format!("{id}-out"), "permission": "allow", "flows": ["egress"], "messages": ["put"], "key_exprs": to_them }));
            subjects.push(json!({ "id": format!("{id}-subject"), "cert_common_names": [subject] }));
            policies.push(json!({ "rules": ["declarations", format!("{id}-in"), format!("{id}-out")], "subjects": [format!("{id}-subject")] }));
        }
        json!({ "enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies })
    }
}

/// `config` (as read from the bridge's Zenoh file `file`) made to use `credentials` over
/// QUIC only, with `acl`'s access control.
pub fn secure(config: &mut zenoh::Config, file: &Path, credentials: &Credentials, acl: &Acl<'_>) -> anyhow::Result<()> {
    let [ca, cert, key] = credentials.files()?;
    let at = |what: &str| format!("Zenoh configuration {}: {what}", file.display());
    for endpoints in ["listen/endpoints", "connect/endpoints"] {
        let now: serde_json::Value =
            serde_json::from_str(&config.get_json(endpoints).map_err(crate::zenoh_error).with_context(|| at(endpoints))?).with_context(|| at(endpoints))?;
        let quic = over_quic(&now).map_err(|e| anyhow::anyhow!("{}: {e}", at(endpoints)))?;
        insert(config, endpoints, &quic).with_context(|| at(endpoints))?;
    }
    let path = |p: &Path| serde_json::Value::String(p.display().to_string());
    let tls = serde_json::json!({
        "root_ca_certificate": path(&ca),
        "listen_certificate": path(&cert),
        "listen_private_key": path(&key),
        "connect_certificate": path(&cert),
        "connect_private_key": path(&key),
        "enable_mtls": true,
        // Hosts are reached by address, and the run's own authority is what identifies
        // them: a certificate of another run's authority is refused whatever its name.
        "verify_name_on_connect": false,
    });
    for (field, value) in tls.as_object().expect("an object") {
        insert(config, &format!("transport/link/tls/{field}"), value).with_context(|| at(&format!("transport/link/tls/{field}")))?;
    }
    insert(config, "access_control", &acl.json()).with_context(|| at("access_control"))
}

fn insert(config: &mut zenoh::Config, key: &str, value: &serde_json::Value) -> anyhow::Result<()> {
    config.insert_json5(key, &value.to_string()).map_err(crate::zenoh_error)
}

/// Endpoints (a list, or one list per mode) with `tcp/` made `quic/`; an endpoint of
/// another protocol is refused (it would not be authenticated).
fn over_quic(endpoints: &serde_json::Value) -> Result<serde_json::Value, String> {
    use serde_json::Value;
    match endpoints {
        Value::Array(list) => list
            .iter()
            .map(|e| match e.as_str() {
                // Settings in an endpoint (after `#`) override the credentials' (Zenoh
                // reads `#enable_mtls=false` or its own authority there).
                Some(s) if s.contains('#') => Err(format!("endpoint {s:?}: settings after '#' would override the run's credentials; give the address alone")),
                Some(s) if s.starts_with("quic/") => Ok(Value::String(s.to_string())),
                Some(s) if s.starts_with("tcp/") => Ok(Value::String(format!("quic/{}", &s[4..]))),
                Some(s) => Err(format!("endpoint {s:?}: only tcp/ (made quic/ with the run's credentials) or quic/ endpoints can be authenticated")),
                None => Err(format!("endpoint {e}: not a string")),
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Value::Array),
        Value::Object(modes) => {
            modes.iter().map(|(mode, list)| Ok((mode.clone(), over_quic(list)?))).collect::<Result<serde_json::Map<_, _>, String>>().map(Value::Object)
        }
        Value::Null => Ok(Value::Null),
        other => Err(format!("{other}: not a list of endpoints")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tcp_endpoints_become_quic_and_others_are_refused() {
        let v = serde_json::json!(["tcp/0.0.0.0:7447", "quic/10.0.0.1:7447"]);
        assert_eq!(over_quic(&v).unwrap(), serde_json::json!(["quic/0.0.0.0:7447", "quic/10.0.0.1:7447"]));
        let per_mode = serde_json::json!({ "peer": ["tcp/127.0.0.1:7447"], "router": [] });
        assert_eq!(over_quic(&per_mode).unwrap(), serde_json::json!({ "peer": ["quic/127.0.0.1:7447"], "router": [] }));
        for other in ["udp/0.0.0.0:7447", "tls/0.0.0.0:7447"] {
            let e = over_quic(&serde_json::json!([other])).unwrap_err();
            assert!(e.contains(other) && e.contains("authenticated"), "{e}");
        }
        for overriding in ["quic/0.0.0.0:7447#enable_mtls=false", "tcp/0.0.0.0:7447#root_ca_certificate=/tmp/mine.pem"] {
            let e = over_quic(&serde_json::json!([overriding])).unwrap_err();
            assert!(e.contains(overriding) && e.contains("override the run's credentials"), "{e}");
        }
    }

    #[test]
    fn each_host_may_put_only_its_own_robots_commands_and_its_own_heartbeat() {
        let hosts = [Peer { name: "b".into(), robots: vec![RobotId::nth(4), RobotId::nth(5)] }, Peer { name: "c".into(), robots: vec![RobotId::nth(6)] }];
        let v = Acl { run: "r1", hosts: &hosts, world: true }.json();
        assert_eq!(v["default_permission"], "deny");
        let rule = |id: &str| v["rules"].as_array().unwrap().iter().find(|r| r["id"] == id).cloned().unwrap();
        assert_eq!(rule("host-b-in")["key_exprs"], serde_json::json!(["enclose/r1/a2w/4", "enclose/r1/a2w/5", "enclose/r1/hosts/b"]));
        assert_eq!(rule("host-b-out")["key_exprs"], serde_json::json!(["enclose/r1/w2a/4", "enclose/r1/w2a/5", "enclose/r1/clock/b"]));
        assert_eq!(rule("host-c-in")["key_exprs"], serde_json::json!(["enclose/r1/a2w/6", "enclose/r1/hosts/c"]));
        assert_eq!(v["subjects"][1]["cert_common_names"], serde_json::json!(["c"]));
        // On host b, the rules are the same keys with the world's host as the subject.
        let v = Acl { run: "r1", hosts: &hosts[..1], world: false }.json();
        assert_eq!(v["subjects"][0]["cert_common_names"], serde_json::json!([WORLD]));
        let rule = |id: &str| v["rules"].as_array().unwrap().iter().find(|r| r["id"] == id).cloned().unwrap();
        assert_eq!(rule("host-b-in")["key_exprs"], serde_json::json!(["enclose/r1/w2a/4", "enclose/r1/w2a/5", "enclose/r1/clock/b"]));
        assert_eq!(rule("host-b-out")["key_exprs"], serde_json::json!(["enclose/r1/a2w/4", "enclose/r1/a2w/5", "enclose/r1/hosts/b"]));
    }

    #[test]
    fn the_configuration_takes_the_credentials_and_missing_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let creds = Credentials { dir: dir.path().to_path_buf(), name: "b".into() };
        let mut config = zenoh::Config::from_json5(r#"{ mode: "peer", connect: { endpoints: ["tcp/127.0.0.1:7447"] }, listen: { endpoints: [] } }"#).unwrap();
        let hosts = [Peer { name: "b".into(), robots: vec![RobotId::nth(2)] }];
        let acl = Acl { run: "r", hosts: &hosts, world: false };
        let e = secure(&mut config, Path::new("z.json5"), &creds, &acl).unwrap_err().to_string();
        assert!(e.contains("ca.pem") && e.contains("does not exist"), "{e}");
        for f in ["ca.pem", "b.pem", "b.key"] {
            std::fs::write(dir.path().join(f), "x").unwrap();
        }
        secure(&mut config, Path::new("z.json5"), &creds, &acl).unwrap();
        assert_eq!(config.get_json("connect/endpoints").unwrap(), r#"["quic/127.0.0.1:7447"]"#);
        assert_eq!(config.get_json("transport/link/tls/enable_mtls").unwrap(), "true");
        assert!(config.get_json("transport/link/tls/listen_private_key").unwrap().contains("b.key"));
        assert_eq!(config.get_json("access_control/default_permission").unwrap(), r#""deny""#);
    }
}
