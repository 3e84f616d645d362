//! `--tls-config FILE`: the certificates a host's processes present and check on a network that
//! is not trusted. The file is TOML; its paths are relative to the file's directory:
//!
//! ```toml
//! ca = "fleet-ca.pem"          # the fleet's CA certificate
//! certificate = "host-a.pem"   # this host's certificate, signed by the CA
//! private_key = "host-a.key"   # this host's private key
//! ```

use std::path::Path;

use anyhow::Context;
use broker_free_net::zenoh::session::TlsFiles;

/// The TLS files `path` names, made absolute and checked to be readable.
pub fn load(path: &Path) -> anyhow::Result<TlsFiles> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let relative: TlsFiles = toml::from_str(&text)
        .with_context(|| format!("{}: a TLS configuration", path.display()))?;
    let dir = path
        .canonicalize()
        .with_context(|| format!("locating {}", path.display()))?
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let file = |p: &Path, what: &str| {
        let full = dir.join(p);
        std::fs::File::open(&full)
            .map(|_| full.clone())
            .with_context(|| format!("{}: {what} {}", path.display(), full.display()))
    };
    Ok(TlsFiles {
        ca: file(&relative.ca, "ca")?,
        certificate: file(&relative.certificate, "certificate")?,
        private_key: file(&relative.private_key, "private_key")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tls_configuration_names_readable_files_relative_to_itself() {
        let dir = std::env::temp_dir().join(format!("corral-tls-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["ca.pem", "a.pem", "a.key"] {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        let config = dir.join("tls.toml");
        std::fs::write(
            &config,
            "ca = \"ca.pem\"\ncertificate = \"a.pem\"\nprivate_key = \"a.key\"\n",
        )
        .unwrap();
        let tls = load(&config).unwrap();
        assert!(tls.ca.is_absolute() && tls.ca.ends_with("ca.pem"));
        std::fs::write(
            &config,
            "ca = \"ca.pem\"\ncertificate = \"a.pem\"\nprivate_key = \"gone.key\"\n",
        )
        .unwrap();
        let why = format!("{:#}", load(&config).unwrap_err());
        assert!(
            why.contains("private_key") && why.contains("gone.key"),
            "{why}"
        );
        std::fs::write(
            &config,
            "ca = \"ca.pem\"\ncertificate = \"a.pem\"\nkey = \"a.key\"\n",
        )
        .unwrap();
        assert!(load(&config).is_err(), "an unknown field is refused");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
