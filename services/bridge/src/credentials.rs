//! A link's TLS files, checked before the session opens, the same on both ends: the key
//! matches the certificate, the certificate was signed by the authority and is in date (now),
//! and it may be used both ways (mutual TLS: each end is a server to the peers that connect
//! and a client of those it connects to). Zenoh finds a bad key at once only where it
//! listens; a connecting end tried again and again in silence (issue 39: a bridge in with a
//! key of another certificate waited forever). Each refusal is bad input naming the file.

use gcnloc_contract::fail::Failure;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, UnixTime};
use std::path::Path;

/// The signatures a certificate may carry (those of make-certs.sh's ECDSA P-256 and the
/// usual others; webpki's *ring* implementations, as rustls's own list).
const SIGNATURES: &[&dyn rustls::pki_types::SignatureVerificationAlgorithm] = &[
    webpki::ring::ECDSA_P256_SHA256,
    webpki::ring::ECDSA_P256_SHA384,
    webpki::ring::ECDSA_P384_SHA256,
    webpki::ring::ECDSA_P384_SHA384,
    webpki::ring::ED25519,
    webpki::ring::RSA_PSS_2048_8192_SHA256_LEGACY_KEY,
    webpki::ring::RSA_PSS_2048_8192_SHA384_LEGACY_KEY,
    webpki::ring::RSA_PSS_2048_8192_SHA512_LEGACY_KEY,
    webpki::ring::RSA_PKCS1_2048_8192_SHA256,
    webpki::ring::RSA_PKCS1_2048_8192_SHA384,
    webpki::ring::RSA_PKCS1_2048_8192_SHA512,
];

/// The files of `--tls-ca`, `--tls-cert` and `--tls-key`.
pub struct TlsFiles<'a> {
    pub ca: &'a Path,
    pub cert: &'a Path,
    pub key: &'a Path,
}

fn bad(option: &str, path: &Path, why: impl std::fmt::Display) -> Failure {
    Failure::bad_input(format!("{option} {}: {why}", path.display()))
}

fn certificate(option: &str, path: &Path) -> Result<CertificateDer<'static>, Failure> {
    CertificateDer::from_pem_file(path).map_err(|e| {
        bad(
            option,
            path,
            format!("no PEM certificate can be read of it ({e})"),
        )
    })
}

impl TlsFiles<'_> {
    /// Whether the three files make a usable identity of the authority, at `now`.
    pub fn check(&self, now: UnixTime) -> Result<(), Failure> {
        let ca = certificate("--tls-ca", self.ca)?;
        let cert = certificate("--tls-cert", self.cert)?;
        let key = PrivateKeyDer::from_pem_file(self.key)
            .map_err(|e| bad("--tls-key", self.key, format!("no PEM private key ({e})")))?;
        let signer = rustls::crypto::ring::sign::any_supported_type(&key)
            .map_err(|e| bad("--tls-key", self.key, format!("not a usable key ({e})")))?;
        rustls::sign::CertifiedKey::new(vec![cert.clone()], signer)
            .keys_match()
            .map_err(|e| {
                bad(
                    "--tls-key",
                    self.key,
                    format!(
                        "not the key of the certificate {} ({e}): give the key made with it",
                        self.cert.display()
                    ),
                )
            })?;
        let anchor = webpki::anchor_from_trusted_cert(&ca)
            .map_err(|e| bad("--tls-ca", self.ca, format!("not a usable authority ({e})")))?;
        let host = webpki::EndEntityCert::try_from(&cert).map_err(|e| {
            bad(
                "--tls-cert",
                self.cert,
                format!("not a usable certificate ({e})"),
            )
        })?;
        for usage in [
            webpki::KeyUsage::server_auth(),
            webpki::KeyUsage::client_auth(),
        ] {
            host.verify_for_usage(
                SIGNATURES,
                std::slice::from_ref(&anchor),
                &[],
                now,
                usage,
                None,
                None,
            )
            .map_err(|e| bad("--tls-cert", self.cert, self.why(e)))?;
        }
        Ok(())
    }

    fn why(&self, e: webpki::Error) -> String {
        let ca = self.ca.display();
        match e {
            webpki::Error::CertExpired { .. } => {
                format!("expired ({e}): make a new one (scripts/make-certs.sh)")
            }
            webpki::Error::CertNotValidYet { .. } => {
                format!("not valid yet ({e}): is this host's clock right?")
            }
            // Another authority of the same name (make-certs.sh names each "gcnloc test CA")
            // shows as a signature this one's key did not make.
            webpki::Error::UnknownIssuer | webpki::Error::InvalidSignatureForPublicKey => {
                format!("not signed by the authority --tls-ca {ca} ({e})")
            }
            webpki::Error::InvalidCertValidity => {
                format!("its validity dates are not valid ({e}): make a new one")
            }
            e => format!("refused against the authority --tls-ca {ca} ({e})"),
        }
    }
}
