//! `magloc keygen`, `magloc sign`, `magloc verify`: the keys that sign
//! weight files, signing an existing file, and checking one as a board
//! would (`magloc_train::keys`, `magloc_shared::format::signature`).

use std::path::PathBuf;

use anyhow::Context as _;

/// The arguments of `magloc keygen`.
#[derive(clap::Args)]
pub struct KeygenArgs {
    /// Directory for the key files (created if missing).
    #[arg(long)]
    pub output: PathBuf,
    /// The files' name: NAME.secret (owner-only) and NAME.pub.
    #[arg(long, default_value = "magloc")]
    pub name: String,
}

/// Runs `magloc keygen`.
///
/// # Errors
/// An existing key file, I/O, the random source.
pub fn keygen(a: KeygenArgs) -> anyhow::Result<()> {
    let (sp, pp, id) = magloc_train::keys::keygen(&a.output, &a.name)?;
    println!("key {id}");
    println!(
        "  secret: {} (owner-only; keep it off the boards and out of version control)",
        sp.display()
    );
    println!(
        "  public: {} (build the firmware with it: MAGLOC_TRUSTED_KEYS={})",
        pp.display(),
        pp.display()
    );
    Ok(())
}

/// The arguments of `magloc sign`.
#[derive(clap::Args)]
pub struct SignArgs {
    /// Weight file to sign (signed already: its signature is replaced).
    #[arg(long)]
    pub weights: PathBuf,
    /// Secret key file (from magloc keygen).
    #[arg(long)]
    pub key: PathBuf,
    /// The release number (from 1; boards refuse one lower than the
    /// highest they have confirmed).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub release: u32,
    /// The signed file to write (may be --weights itself).
    #[arg(long)]
    pub output: PathBuf,
}

/// Runs `magloc sign`.
///
/// # Errors
/// The key's, the file's (it must decode as a weight file), the write's.
pub fn sign(a: SignArgs) -> anyhow::Result<()> {
    let key = magloc_train::keys::SecretKey::read(&a.key)?;
    let file =
        std::fs::read(&a.weights).with_context(|| format!("reading {}", a.weights.display()))?;
    let q = magloc_train::inference::QuantModel::from_file(&a.weights, file)?;
    let signed = key.sign(&q.bytes, a.release)?;
    magloc_train::atomic::write_atomically(&a.output, |f| Ok(f.write_all(&signed)?))?;
    println!(
        "{}: {} signed by key {} for release {} ({} bytes)",
        a.output.display(),
        q.weights().name,
        key.id(),
        a.release,
        signed.len()
    );
    Ok(())
}

/// The arguments of `magloc verify`.
#[derive(clap::Args)]
pub struct VerifyArgs {
    /// Signed weight file.
    #[arg(long)]
    pub weights: PathBuf,
    /// Public key file(s) to trust (from magloc keygen; a file may list
    /// several keys). Default: the list this checkout's firmware is built
    /// with, firmware/keys/trusted.pub.
    #[arg(long)]
    pub key: Vec<PathBuf>,
}

/// Runs `magloc verify`: exit status 0 only for a good signature by a
/// trusted key on a file that decodes.
///
/// # Errors
/// Unsigned, an untrusted key, a signature that does not verify, a body
/// that does not decode: each named.
pub fn verify(a: VerifyArgs) -> anyhow::Result<()> {
    let keys = if a.key.is_empty() {
        vec![magloc_train::keys::checkout_trusted_list()]
    } else {
        a.key
    };
    let trusted = magloc_train::keys::read_public(&keys)?;
    let file =
        std::fs::read(&a.weights).with_context(|| format!("reading {}", a.weights.display()))?;
    let s = magloc_shared::format::signature::verify(&file, &trusted)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.weights.display()))?;
    let w = magloc_shared::format::weights::Weights::from_bytes(s.body).map_err(|e| {
        anyhow::anyhow!(
            "{}: signed, but the weight file is refused: {e}",
            a.weights.display()
        )
    })?;
    println!(
        "{}: good signature by key {}, release {}; {} ({} bytes)",
        a.weights.display(),
        s.key,
        s.release,
        w.name,
        s.body.len()
    );
    Ok(())
}
