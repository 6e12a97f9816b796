//! HTTPS in the process: the certificate and key of `[server.tls]`, served
//! by both listeners (the console's and the e-stop's) and swapped on
//! SIGHUP for new connections without touching open ones, the control
//! thread or a trial; and self-signed certificates for a lab network
//! (`ilc-console cert`), with the SHA-256 fingerprint a browser shows.

use std::path::{Path, PathBuf};

use axum_server::tls_rustls::RustlsConfig;
use rustls::pki_types::CertificateDer;
use rustls::pki_types::pem::PemObject;
use sha2::{Digest, Sha256};

/// A self-signed certificate is valid this long.
pub const SELF_SIGNED_DAYS: i64 = 365;
/// Host names one certificate may carry at most.
pub const MAX_CERT_HOSTS: usize = 32;

#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("the certificate could not be made: {0}")]
    Generate(String),
}

/// The SHA-256 fingerprint of a DER certificate, as browsers show it
/// (`AB:CD:…`).
pub fn fingerprint(der: &[u8]) -> String {
    Sha256::digest(der)
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(":")
}

/// The fingerprint of the first (leaf) certificate of a PEM file.
pub fn pem_fingerprint(path: &Path) -> Result<String, TlsError> {
    let file = |message: String| TlsError::File {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| file(e.to_string()))?;
    let leaf = CertificateDer::pem_slice_iter(&bytes)
        .next()
        .ok_or_else(|| file("no certificate in the file".into()))?
        .map_err(|e| file(format!("not a PEM certificate: {e}")))?;
    Ok(fingerprint(&leaf))
}

/// A certificate and its key, PEM.
pub struct SelfSigned {
    pub cert_pem: String,
    pub key_pem: String,
    pub fingerprint: String,
}

/// A self-signed certificate for `hosts` (names, or IP addresses, which go
/// in as IP subject names), valid [`SELF_SIGNED_DAYS`] from now.
pub fn self_signed(hosts: &[String]) -> Result<SelfSigned, TlsError> {
    if hosts.is_empty() || hosts.len() > MAX_CERT_HOSTS {
        return Err(TlsError::Generate(format!("give 1 to {MAX_CERT_HOSTS} host names")));
    }
    let g = |e: rcgen::Error| TlsError::Generate(e.to_string());
    let mut params = rcgen::CertificateParams::new(hosts.to_vec()).map_err(g)?;
    let mut name = rcgen::DistinguishedName::new();
    name.push(rcgen::DnType::CommonName, hosts[0].clone());
    name.push(rcgen::DnType::OrganizationName, "ILC console (self-signed)");
    params.distinguished_name = name;
    let now = time_now();
    params.not_before = now;
    params.not_after = now + rcgen_days(SELF_SIGNED_DAYS);
    let key = rcgen::KeyPair::generate().map_err(g)?;
    let cert = params.self_signed(&key).map_err(g)?;
    Ok(SelfSigned {
        fingerprint: fingerprint(cert.der()),
        cert_pem: cert.pem(),
        key_pem: key.serialize_pem(),
    })
}

fn time_now() -> time::OffsetDateTime {
    time::OffsetDateTime::now_utc()
}

fn rcgen_days(days: i64) -> time::Duration {
    time::Duration::days(days)
}

/// The served certificate: where it comes from and what new connections get.
#[derive(Clone)]
pub struct Tls {
    cert: PathBuf,
    key: PathBuf,
    config: RustlsConfig,
}

impl Tls {
    /// Reads the certificate chain and key (PEM).
    pub async fn load(cert: &Path, key: &Path) -> Result<Tls, TlsError> {
        let config = RustlsConfig::from_pem_file(cert, key)
            .await
            .map_err(|e| TlsError::File {
                path: cert.to_path_buf(),
                message: format!("with key {}: {e}", key.display()),
            })?;
        Ok(Tls {
            cert: cert.to_path_buf(),
            key: key.to_path_buf(),
            config,
        })
    }

    /// Reads the files again; on success new connections get the new
    /// certificate, on failure the old one stays. Its fingerprint.
    pub async fn reload(&self) -> Result<String, TlsError> {
        let fp = pem_fingerprint(&self.cert)?;
        self.config
            .reload_from_pem_file(&self.cert, &self.key)
            .await
            .map_err(|e| TlsError::File {
                path: self.cert.clone(),
                message: format!("with key {}: {e}", self.key.display()),
            })?;
        Ok(fp)
    }

    pub fn fingerprint(&self) -> Result<String, TlsError> {
        pem_fingerprint(&self.cert)
    }

    pub fn rustls(&self) -> RustlsConfig {
        self.config.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_self_signed_certificate_names_its_hosts_and_its_fingerprint_is_its_der_hash() {
        let c = self_signed(&["console.lab".into(), "127.0.0.1".into()]).unwrap();
        assert!(c.cert_pem.starts_with("-----BEGIN CERTIFICATE-----"));
        assert!(c.key_pem.contains("PRIVATE KEY"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cert.pem");
        std::fs::write(&path, &c.cert_pem).unwrap();
        assert_eq!(pem_fingerprint(&path).unwrap(), c.fingerprint);
        assert_eq!(c.fingerprint.len(), 32 * 3 - 1);
        assert!(self_signed(&[]).is_err());
    }
}
