//! `ilc-console cert`: a self-signed certificate and key for a lab network.

use std::path::PathBuf;

use super::anyhow_lite::Result;

#[derive(Debug, Clone, clap::Args)]
pub struct CertArgs {
    /// Folder for `cert.pem` and `key.pem` (the key readable by its owner only).
    #[arg(long)]
    pub out: PathBuf,
    /// The names and addresses the console is reached by (repeat or separate by commas).
    #[arg(long = "host", required = true, value_delimiter = ',')]
    pub hosts: Vec<String>,
    /// Replace files that exist.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: &CertArgs) -> Result<()> {
    let made = crate::tls::self_signed(&args.hosts)?;
    crate::config::create_private_dir(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let (cert, key) = (args.out.join("cert.pem"), args.out.join("key.pem"));
    for p in [&cert, &key] {
        if p.exists() && !args.force {
            return Err(format!("{} exists (--force replaces it)", p.display()).into());
        }
    }
    super::tokens::write_private(&key, made.key_pem.as_bytes())?;
    std::fs::write(&cert, made.cert_pem.as_bytes()).map_err(|e| format!("cannot write {}: {e}", cert.display()))?;
    // Absolute: `[server.tls]` paths are relative to the config file, not here.
    let (cert, key) = (std::fs::canonicalize(&cert)?, std::fs::canonicalize(&key)?);
    println!("certificate: {}", cert.display());
    println!("key:         {} (mode 0600)", key.display());
    println!("hosts:       {}", args.hosts.join(", "));
    println!(
        "valid:       {} days; self-signed, so each browser asks once",
        crate::tls::SELF_SIGNED_DAYS
    );
    println!("SHA-256 fingerprint: {}", made.fingerprint);
    println!("  compare it with the browser's certificate viewer before accepting the certificate");
    println!(
        "serve it with\n  [server.tls]\n  cert = {:?}\n  key = {:?}",
        cert.display().to_string(),
        key.display().to_string()
    );
    Ok(())
}
