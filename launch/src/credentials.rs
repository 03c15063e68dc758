//! The credentials of a run's links between hosts (see `enclose_bridge::secure`): a
//! certificate authority made for them alone and one certificate per host, whose common
//! name is the host's name (`world` for the world's host). The authority's key is thrown
//! away once the hosts' certificates are signed, so nobody can make another certificate
//! the hosts would take; each key file is readable by its owner only.

use std::path::Path;

/// What went wrong making credentials, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum CredentialsError {
    #[error("making the certificate of {name:?}: {source}")]
    Certificate { name: String, source: rcgen::Error },
    #[error("writing {path}: {source}")]
    Write { path: String, source: std::io::Error },
    #[error("{path} is there already: a new set would shut out every host given that one; make it in another directory (or remove that set)")]
    Exists { path: String },
    #[error("{path} is not empty: make the credentials in a new or empty directory")]
    NotEmpty { path: String },
}

/// Makes in `dir` (created if needed, readable by its owner only; it must hold no
/// credentials yet) `ca.pem` and, for the world's host and each of `hosts`, `NAME.pem` and
/// `NAME.key`. A set already there is not replaced: the hosts given it would be shut out.
pub fn make(dir: &Path, hosts: &[&str]) -> Result<(), CredentialsError> {
    use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose};
    let cert_error = |name: &str| {
        let name = name.to_string();
        move |source| CredentialsError::Certificate { name: name.clone(), source }
    };
    let at_dir = |source| CredentialsError::Write { path: dir.display().to_string(), source };
    if dir.join("ca.pem").exists() {
        return Err(CredentialsError::Exists { path: dir.join("ca.pem").display().to_string() });
    }
    // Only a directory of its own is made the owner's alone: an existing one (a home
    // directory, `.`) keeps its permissions and must be empty.
    if dir.exists() {
        if std::fs::read_dir(dir).map_err(at_dir)?.next().is_some() {
            return Err(CredentialsError::NotEmpty { path: dir.display().to_string() });
        }
    } else {
        use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(dir).map_err(at_dir)?;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(at_dir)?;
    }
    let ca_key = KeyPair::generate().map_err(cert_error("the authority"))?;
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(cert_error("the authority"))?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.distinguished_name.push(DnType::CommonName, "enclose run authority");
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::DigitalSignature];
    let ca_cert = ca.self_signed(&ca_key).map_err(cert_error("the authority"))?;
    write(&dir.join("ca.pem"), ca_cert.pem().as_bytes(), false)?;
    let issuer = Issuer::new(ca, ca_key);
    for name in std::iter::once(enclose_bus::WORLD_HOST).chain(hosts.iter().copied()) {
        let key = KeyPair::generate().map_err(cert_error(name))?;
        let mut p = CertificateParams::new(vec![name.to_string()]).map_err(cert_error(name))?;
        p.distinguished_name.push(DnType::CommonName, name);
        p.use_authority_key_identifier_extension = true;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        // Each host both listens and connects: it is a TLS server and a client.
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let cert = p.signed_by(&key, &issuer).map_err(cert_error(name))?;
        write(&dir.join(format!("{name}.pem")), cert.pem().as_bytes(), false)?;
        write(&dir.join(format!("{name}.key")), key.serialize_pem().as_bytes(), true)?;
    }
    Ok(())
}

/// Writes `bytes` to `path`, readable by its owner only when `secret`.
fn write(path: &Path, bytes: &[u8], secret: bool) -> Result<(), CredentialsError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let failed = |source| CredentialsError::Write { path: path.display().to_string(), source };
    let mut options = std::fs::OpenOptions::new();
    // A new file (create_new): a key file already there would keep its permissions.
    options.write(true).create_new(true);
    if secret {
        options.mode(0o600);
    }
    let mut f = options.open(path).map_err(failed)?;
    f.write_all(bytes).and_then(|()| f.sync_all()).map_err(failed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_set_has_the_authority_and_a_certificate_and_a_secret_key_per_host() {
        let parent = tempfile::tempdir().unwrap();
        let dir = tempfile::TempDir::new_in(parent.path()).unwrap();
        std::fs::remove_dir(dir.path()).unwrap();
        make(dir.path(), &["b", "c"]).unwrap();
        let pem = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();
        assert!(pem("ca.pem").starts_with("-----BEGIN CERTIFICATE-----"));
        for name in ["world", "b", "c"] {
            assert!(pem(&format!("{name}.pem")).starts_with("-----BEGIN CERTIFICATE-----"), "{name}");
            assert!(pem(&format!("{name}.key")).contains("PRIVATE KEY"), "{name}");
            let mode = std::fs::metadata(dir.path().join(format!("{name}.key"))).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{name}.key is the owner's alone: {mode:o}");
        }
        assert!(!dir.path().join("ca.key").exists(), "the authority's key is not kept");
        assert_eq!(std::fs::metadata(dir.path()).unwrap().permissions().mode() & 0o077, 0, "the directory is the owner's alone");
        let again = make(dir.path(), &["b"]).unwrap_err().to_string();
        assert!(again.contains("ca.pem is there already"), "a set is not replaced: {again}");
        let busy = parent.path().join("busy");
        std::fs::create_dir(&busy).unwrap();
        std::fs::write(busy.join("notes.txt"), "mine").unwrap();
        let e = make(&busy, &["b"]).unwrap_err().to_string();
        assert!(e.contains("is not empty"), "a directory with other files is left alone: {e}");
        // Two sets are two authorities.
        let other = tempfile::tempdir().unwrap();
        make(other.path(), &["b"]).unwrap();
        assert_ne!(pem("ca.pem"), std::fs::read_to_string(other.path().join("ca.pem")).unwrap());
    }
}
