//! Signing keys for weight files (`magloc keygen`, `sign`, `verify`,
//! `export --sign`, `flash --key`): Ed25519 (RFC 8032) through
//! [`magloc_shared::format::signature`], the code the board verifies with.
//!
//! Key files are one line of text each, so that they can be read, diffed
//! and listed:
//!
//! - secret: `magloc-ed25519-secret-key <64 hex digits: the 32-byte seed>`,
//!   created with owner-only permissions (0600), never printed;
//! - public: `magloc-ed25519-public-key <64 hex digits> [a name]`; a file of
//!   several such lines (and `#` comments) is a list of trusted keys, as
//!   `firmware/keys/trusted.pub` is for the firmware's build.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use magloc_shared::format::signature::{self, KeyId, PublicKey};

/// The first word of a secret key file's line.
pub const SECRET_TAG: &str = "magloc-ed25519-secret-key";
/// The first word of a public key line.
pub const PUBLIC_TAG: &str = "magloc-ed25519-public-key";

/// The development key's secret, public in this repository: the firmware
/// built from this checkout trusts it (its build says so) so that the QEMU
/// tests and `magloc qemu` can sign. A fleet's firmware must not.
pub const DEVELOPMENT_SECRET: &str = include_str!("../../firmware/keys/development.secret");

/// The trusted list the firmware in this checkout is built with (unless
/// `MAGLOC_TRUSTED_KEYS` names another when it is built).
pub fn checkout_trusted_list() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware/keys/trusted.pub")
}

/// A secret key (its seed).
pub struct SecretKey {
    seed: [u8; 32],
}

impl std::fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SecretKey(id {})", self.id())
    }
}

fn hex32(s: &str) -> Option<[u8; 32]> {
    if s.len() != 64 || !s.is_ascii() {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

impl SecretKey {
    /// A new key from the operating system's random source.
    ///
    /// # Errors
    /// The random source failing.
    pub fn generate() -> Result<SecretKey> {
        let mut seed = [0u8; 32];
        getrandom::fill(&mut seed)
            .map_err(|e| anyhow::anyhow!("the operating system's random source: {e}"))?;
        Ok(SecretKey { seed })
    }

    /// Parses a secret key file's text (`what` names it in errors).
    ///
    /// # Errors
    /// Not one `magloc-ed25519-secret-key` line with 64 hex digits.
    pub fn parse(text: &str, what: &str) -> Result<SecretKey> {
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'));
        let line = lines.next().unwrap_or("");
        let mut w = line.split_whitespace();
        match (w.next(), w.next(), w.next(), lines.next()) {
            (Some(SECRET_TAG), Some(h), None, None) => match hex32(h) {
                Some(seed) => Ok(SecretKey { seed }),
                None => bail!("{what}: the secret key is not 64 hexadecimal digits"),
            },
            (Some(PUBLIC_TAG), ..) => {
                bail!(
                    "{what}: a public key; signing needs the secret key file (from magloc keygen)"
                )
            }
            _ => bail!(
                "{what}: not a magloc secret key file (one line: {SECRET_TAG} <64 hex digits>)"
            ),
        }
    }

    /// Reads a secret key file.
    ///
    /// # Errors
    /// I/O, the format ([`SecretKey::parse`]), or a file others can read.
    pub fn read(path: &Path) -> Result<SecretKey> {
        let bytes = std::fs::read(path)
            .with_context(|| format!("reading the secret key {}", path.display()))?;
        let text = String::from_utf8_lossy(&bytes);
        let key = SecretKey::parse(&text, &path.display().to_string())?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(path)
                .with_context(|| format!("{}", path.display()))?
                .permissions()
                .mode();
            if mode & 0o077 != 0 && text.trim() != DEVELOPMENT_SECRET.trim() {
                bail!(
                    "{}: readable by others (mode {:o}); a secret key must be the owner's alone: chmod 600 {}",
                    path.display(),
                    mode & 0o777,
                    path.display()
                );
            }
        }
        Ok(key)
    }

    /// The development key ([`DEVELOPMENT_SECRET`]).
    pub fn development() -> SecretKey {
        SecretKey::parse(DEVELOPMENT_SECRET, "firmware/keys/development.secret")
            .expect("the repository's development key parses")
    }

    /// Its public key.
    pub fn public(&self) -> PublicKey {
        signature::public_key(&self.seed)
    }

    /// Its public key's id.
    pub fn id(&self) -> KeyId {
        KeyId::of(&self.public())
    }

    /// `file` (a weight file, signed or not: an old trailer is replaced)
    /// signed for `release`.
    ///
    /// # Errors
    /// A release of 0 (reserved: a board that never confirmed one).
    pub fn sign(&self, file: &[u8], release: u32) -> Result<Vec<u8>> {
        if release == 0 {
            bail!("--release 0: releases count from 1 (0 is a board that has confirmed none)");
        }
        let body = match signature::split(file) {
            Ok(s) => s.body,
            Err(_) => file,
        };
        Ok(signature::sign(body, release, &self.seed)?)
    }
}

/// A public key line for `key`, with `name`.
pub fn public_line(key: &PublicKey, name: &str) -> String {
    format!("{PUBLIC_TAG} {} {name}\n", hex(key))
}

/// Parses public key lines (`what` names the file in errors).
///
/// # Errors
/// A line that is not a public key, a secret key given as a public one, or
/// no key at all.
pub fn parse_public(text: &str, what: &str) -> Result<Vec<PublicKey>> {
    let mut keys = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let mut w = l.split_whitespace();
        match (w.next(), w.next()) {
            (Some(PUBLIC_TAG), Some(h)) => match hex32(h) {
                Some(k) => keys.push(k),
                None => bail!(
                    "{what}:{}: the public key is not 64 hexadecimal digits",
                    i + 1
                ),
            },
            (Some(SECRET_TAG), _) => bail!(
                "{what}:{}: a secret key; give the public key file (.pub)",
                i + 1
            ),
            _ => bail!(
                "{what}:{}: not a public key line ({PUBLIC_TAG} <64 hex digits> [name])",
                i + 1
            ),
        }
    }
    if keys.is_empty() {
        bail!("{what}: no public key in it");
    }
    Ok(keys)
}

/// Reads public keys from each file.
///
/// # Errors
/// I/O and [`parse_public`]'s.
pub fn read_public(paths: &[PathBuf]) -> Result<Vec<PublicKey>> {
    let mut keys = Vec::new();
    for p in paths {
        let bytes =
            std::fs::read(p).with_context(|| format!("reading the public key {}", p.display()))?;
        keys.extend(parse_public(
            &String::from_utf8_lossy(&bytes),
            &p.display().to_string(),
        )?);
    }
    Ok(keys)
}

/// Writes a new key pair: `DIR/NAME.secret` (0600, refused if it exists)
/// and `DIR/NAME.pub`. Returns both paths and the key's id.
///
/// # Errors
/// An existing key file, I/O.
pub fn keygen(dir: &Path, name: &str) -> Result<(PathBuf, PathBuf, KeyId)> {
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        bail!("--name {name:?}: a file name without a path");
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let sp = dir.join(format!("{name}.secret"));
    let pp = dir.join(format!("{name}.pub"));
    for p in [&sp, &pp] {
        if p.exists() {
            bail!(
                "{}: exists; a key is never overwritten (move it away first)",
                p.display()
            );
        }
    }
    let key = SecretKey::generate()?;
    {
        use std::io::Write as _;
        let mut o = std::fs::OpenOptions::new();
        o.write(true).create_new(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::OpenOptionsExt as _;
            o.mode(0o600);
        }
        let mut f = o
            .open(&sp)
            .with_context(|| format!("creating {}", sp.display()))?;
        writeln!(f, "{SECRET_TAG} {}", hex(&key.seed))
            .and_then(|()| f.sync_all())
            .with_context(|| format!("writing {}", sp.display()))?;
    }
    let line = public_line(&key.public(), name);
    crate::atomic::write_atomically(&pp, |f| Ok(f.write_all(line.as_bytes())?))?;
    Ok((sp, pp, key.id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip_and_the_secret_is_the_owners_alone() {
        let dir = tempfile::tempdir().unwrap();
        let (sp, pp, id) = keygen(dir.path(), "owner").unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(&sp).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        let sk = SecretKey::read(&sp).unwrap();
        assert_eq!(sk.id(), id);
        assert_eq!(
            read_public(std::slice::from_ref(&pp)).unwrap(),
            vec![sk.public()]
        );
        assert!(keygen(dir.path(), "owner").is_err(), "overwrote a key");
        assert!(format!("{sk:?}").contains(&id.to_string()));
        let text = std::fs::read_to_string(&sp).unwrap();
        assert!(!format!("{sk:?}").contains(&text[SECRET_TAG.len() + 1..][..64]));
        // Each file in the other's place is named.
        let e = SecretKey::read(&pp).unwrap_err().to_string();
        assert!(e.contains("a public key"), "{e}");
        let e = read_public(&[sp]).unwrap_err().to_string();
        assert!(e.contains("a secret key"), "{e}");
        let e = parse_public("# nothing\n", "k.pub")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no public key"), "{e}");
        let e = parse_public("magloc-ed25519-public-key abc\n", "k.pub")
            .unwrap_err()
            .to_string();
        assert!(e.contains("k.pub:1"), "{e}");
    }

    #[test]
    fn the_development_key_is_in_the_checkouts_trusted_list() {
        let dev = SecretKey::development();
        let trusted = read_public(&[checkout_trusted_list()]).unwrap();
        assert!(trusted.contains(&dev.public()));
        assert!(dev
            .sign(b"x", 0)
            .unwrap_err()
            .to_string()
            .contains("--release 0"));
    }
}
