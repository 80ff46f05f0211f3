//! Signed weight files: only the owner's weights, and only forward.
//!
//! A signed weight file is the weight file itself, unchanged, followed by a
//! trailer of [`TRAILER_LEN`] bytes (all integers little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 8 | [`MAGIC`], `MLWSIG01` |
//! | 4 | the weight file's length (the bytes before the trailer) |
//! | 4 | the release number (the board refuses one lower than it has confirmed) |
//! | 8 | the signing key's id (the first 8 bytes of its public key) |
//! | 64 | the Ed25519 signature (RFC 8032) |
//!
//! The signed message is every byte of the file before the signature: the
//! weight file, the magic, its length, the release and the key id, so none
//! of them can be changed or moved to another file without the key.
//! The slot header's sequence number is written when a file is flashed and
//! is not signed: it only breaks ties between two files of the same release
//! (the release orders slots first, [`crate::format::slots::Opened::rank`]).
//!
//! Verification is ed25519-compact's (built with `opt_size`): the smallest
//! code of the maintained Ed25519 crates measured on the Cortex-M4F
//! (`docs/security.md`, "Signed weights").

/// The trailer's first 8 bytes.
pub const MAGIC: [u8; 8] = *b"MLWSIG01";
/// Bytes of the trailer.
pub const TRAILER_LEN: usize = 8 + 4 + 4 + 8 + 64;
/// Bytes of a public key.
pub const PUBLIC_KEY_LEN: usize = 32;
/// The most keys a board trusts at once (a list, for rotation).
pub const MAX_KEYS: usize = 4;

/// An Ed25519 public key's bytes.
pub type PublicKey = [u8; PUBLIC_KEY_LEN];

/// A key's short name: the first 8 bytes of its public key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeyId(pub [u8; 8]);

/// In hexadecimal, as [`core::fmt::Display`] writes it (and the host's
/// `magloc verify` and `keygen`).
#[cfg(feature = "defmt")]
impl defmt::Format for KeyId {
    fn format(&self, f: defmt::Formatter<'_>) {
        let b = self.0;
        defmt::write!(
            f,
            "{=u8:02x}{=u8:02x}{=u8:02x}{=u8:02x}{=u8:02x}{=u8:02x}{=u8:02x}{=u8:02x}",
            b[0],
            b[1],
            b[2],
            b[3],
            b[4],
            b[5],
            b[6],
            b[7]
        )
    }
}

impl KeyId {
    /// The id of `key`.
    pub fn of(key: &PublicKey) -> KeyId {
        let mut id = [0u8; 8];
        id.copy_from_slice(&key[..8]);
        KeyId(id)
    }
}

impl core::fmt::Display for KeyId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

/// A signed file's parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signed<'a> {
    /// The weight file (what the decoder reads).
    pub body: &'a [u8],
    /// The release number.
    pub release: u32,
    /// Who signed it.
    pub key: KeyId,
    /// The signature.
    pub signature: [u8; 64],
    /// The signed message: the body and the trailer up to the signature.
    pub message: &'a [u8],
}

/// Why a file's signature was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SignatureError {
    /// No trailer: an unsigned weight file.
    Unsigned,
    /// A trailer begins but the file ends before it does: a signed file
    /// cut short (in transfer, by a full disk).
    Cut {
        /// Bytes of the trailer that are missing.
        missing: u32,
    },
    /// The trailer's length field is not the bytes before it (a trailer cut
    /// from another file, or a file cut or extended after signing).
    Length {
        /// What the trailer says.
        stated: u32,
        /// What precedes it.
        actual: u32,
    },
    /// Signed by a key this board does not trust.
    UntrustedKey(KeyId),
    /// The signature does not verify with the trusted key of that id: the
    /// file or its trailer changed after signing.
    BadSignature(KeyId),
}

impl core::fmt::Display for SignatureError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SignatureError::Unsigned => write!(f, "unsigned (no MLWSIG01 trailer)"),
            SignatureError::Cut { missing } => write!(
                f,
                "a signed file cut short: its MLWSIG01 trailer lacks its last {missing} bytes"
            ),
            SignatureError::Length { stated, actual } => write!(
                f,
                "signature trailer is for a file of {stated} bytes, this one has {actual}"
            ),
            SignatureError::UntrustedKey(k) => {
                write!(f, "signed by key {k}, which is not a trusted key")
            }
            SignatureError::BadSignature(k) => write!(
                f,
                "signature by key {k} does not match the file (changed after signing)"
            ),
        }
    }
}

impl core::error::Error for SignatureError {}

/// The parts of a signed file, unverified.
///
/// # Errors
/// [`SignatureError::Unsigned`], [`SignatureError::Length`].
pub fn split(file: &[u8]) -> Result<Signed<'_>, SignatureError> {
    let n = file.len();
    if n < TRAILER_LEN || file[n - TRAILER_LEN..n - TRAILER_LEN + 8] != MAGIC {
        return Err(
            cut(file).map_or(SignatureError::Unsigned, |missing| SignatureError::Cut {
                missing,
            }),
        );
    }
    let t = &file[n - TRAILER_LEN..];
    let u = |i: usize| u32::from_le_bytes([t[i], t[i + 1], t[i + 2], t[i + 3]]);
    let actual = (n - TRAILER_LEN) as u32;
    if u(8) != actual {
        return Err(SignatureError::Length {
            stated: u(8),
            actual,
        });
    }
    let mut key = [0u8; 8];
    key.copy_from_slice(&t[16..24]);
    let mut signature = [0u8; 64];
    signature.copy_from_slice(&t[24..]);
    Ok(Signed {
        body: &file[..n - TRAILER_LEN],
        release: u(12),
        key: KeyId(key),
        signature,
        message: &file[..n - 64],
    })
}

/// Where a trailer begins within the last [`TRAILER_LEN`] bytes of `file`
/// but does not end with it: the bytes missing. A trailer is its magic
/// followed, where that much is left, by the length of the bytes before it.
fn cut(file: &[u8]) -> Option<u32> {
    let n = file.len();
    (n.saturating_sub(TRAILER_LEN - 1)..n.saturating_sub(MAGIC.len() - 1))
        .find(|&p| {
            file[p..p + MAGIC.len()] == MAGIC
                && file
                    .get(p + 8..p + 12)
                    .is_none_or(|l| u32::from_le_bytes([l[0], l[1], l[2], l[3]]) as usize == p)
        })
        .map(|p| (TRAILER_LEN - (n - p)) as u32)
}

/// The parts of `file` when its signature verifies with one of `keys`.
///
/// # Errors
/// [`SignatureError`]: unsigned, a trailer that does not fit the file, a
/// key not in `keys`, a signature that does not verify.
pub fn verify<'a>(file: &'a [u8], keys: &[PublicKey]) -> Result<Signed<'a>, SignatureError> {
    let s = split(file)?;
    let key = keys
        .iter()
        .find(|k| KeyId::of(k) == s.key)
        .ok_or(SignatureError::UntrustedKey(s.key))?;
    let pk = ed25519_compact::PublicKey::new(*key);
    let sig = ed25519_compact::Signature::new(s.signature);
    pk.verify(s.message, &sig)
        .map_err(|_| SignatureError::BadSignature(s.key))?;
    Ok(s)
}

/// The public key of the secret key `seed` (RFC 8032's 32-byte seed).
pub fn public_key(seed: &[u8; 32]) -> PublicKey {
    *ed25519_compact::KeyPair::from_seed(ed25519_compact::Seed::new(*seed)).pk
}

/// `body` (a weight file, unsigned) with a trailer signed by `seed` for
/// `release`. Ed25519 signatures are deterministic: the same inputs give
/// the same bytes.
///
/// # Errors
/// [`SignatureError::Length`] for a body of 4 GiB or more (the length field).
#[cfg(feature = "std")]
pub fn sign(
    body: &[u8],
    release: u32,
    seed: &[u8; 32],
) -> Result<std::vec::Vec<u8>, SignatureError> {
    let actual = u32::try_from(body.len()).map_err(|_| SignatureError::Length {
        stated: u32::MAX,
        actual: u32::MAX,
    })?;
    let kp = ed25519_compact::KeyPair::from_seed(ed25519_compact::Seed::new(*seed));
    let mut out = std::vec::Vec::with_capacity(body.len() + TRAILER_LEN);
    out.extend_from_slice(body);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&actual.to_le_bytes());
    out.extend_from_slice(&release.to_le_bytes());
    out.extend_from_slice(&KeyId::of(&kp.pk).0);
    let sig = kp.sk.sign(&out, None);
    out.extend_from_slice(sig.as_ref());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RFC 8032, section 7.1, TEST 1 (the empty message) and TEST 2.
    #[test]
    fn the_rfc_8032_vectors_verify() {
        fn hex<const N: usize>(s: &str) -> [u8; N] {
            let mut o = [0u8; N];
            for (i, b) in o.iter_mut().enumerate() {
                *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap();
            }
            o
        }
        let cases = [
            (
                "9d61b19deffd5a60ba844af492ec2cc44449c5697b326919703bac031cae7f60",
                "d75a980182b10ab7d54bfed3c964073a0ee172f3daa62325af021a68f707511a",
                &[][..],
                "e5564300c360ac729086e2cc806e828a84877f1eb8e5d974d873e065224901555fb8821590a33bacc61e39701cf9b46bd25bf5f0595bbe24655141438e7a100b",
            ),
            (
                "4ccd089b28ff96da9db6c346ec114e0f5b8a319f35aba624da8cf6ed4fb8a6fb",
                "3d4017c3e843895a92b70aa74d1b7ebc9c982ccf2ec4968cc0cd55f12af4660c",
                &[0x72][..],
                "92a009a9f0d4cab8720e820b5f642540a2b27b5416503f8fb3762223ebdb69da085ac1e43e15996e458f3613d0f11d8c387b2eaeb4302aeeb00d291612bb0c00",
            ),
        ];
        for (seed, pk, msg, sig) in cases {
            let seed: [u8; 32] = hex(seed);
            let pk: [u8; 32] = hex(pk);
            assert_eq!(public_key(&seed), pk);
            let kp = ed25519_compact::KeyPair::from_seed(ed25519_compact::Seed::new(seed));
            let s = kp.sk.sign(msg, None);
            assert_eq!(s.as_ref(), &hex::<64>(sig)[..]);
        }
    }

    #[test]
    fn a_signed_file_verifies_and_every_change_is_refused() {
        let seed = [7u8; 32];
        let pk = public_key(&seed);
        let other = public_key(&[8u8; 32]);
        let body: std::vec::Vec<u8> = (0..300u32).map(|i| (i * 7) as u8).collect();
        let signed = sign(&body, 5, &seed).unwrap();
        let s = verify(&signed, &[other, pk]).unwrap();
        assert_eq!((s.body, s.release, s.key), (&body[..], 5, KeyId::of(&pk)));
        assert_eq!(verify(&body, &[pk]), Err(SignatureError::Unsigned));
        // Cut anywhere inside its trailer, a signed file says so.
        for k in 1..TRAILER_LEN - 7 {
            assert_eq!(
                split(&signed[..signed.len() - k]),
                Err(SignatureError::Cut { missing: k as u32 }),
                "cut by {k}"
            );
        }
        // Cut into the magic itself, it is no longer seen as signed.
        assert_eq!(
            split(&signed[..signed.len() - (TRAILER_LEN - 4)]),
            Err(SignatureError::Unsigned)
        );
        assert_eq!(
            verify(&signed, &[other]),
            Err(SignatureError::UntrustedKey(KeyId::of(&pk)))
        );
        for i in 0..signed.len() {
            let mut b = signed.clone();
            b[i] ^= 0x20;
            assert!(
                verify(&b, &[pk]).is_err(),
                "byte {i} changed, still verifies"
            );
        }
        // Another file's trailer, and the trailer on a cut file.
        let theirs = sign(&body[1..], 5, &seed).unwrap();
        let mut spliced = body.clone();
        spliced.extend_from_slice(&theirs[theirs.len() - TRAILER_LEN..]);
        assert_eq!(
            verify(&spliced, &[pk]),
            Err(SignatureError::Length {
                stated: 299,
                actual: 300
            })
        );
        let mut same_len = body.clone();
        same_len[0] ^= 1;
        same_len.extend_from_slice(&signed[signed.len() - TRAILER_LEN..]);
        assert_eq!(
            verify(&same_len, &[pk]),
            Err(SignatureError::BadSignature(KeyId::of(&pk)))
        );
    }
}
