//! `magloc backwards`: Play traces backwards (the same places in the
//! opposite order, as a walker who retraces the recording would pass them):
//! a protocol for a localiser that must work whichever way a corridor is
//! walked.

use std::path::PathBuf;

use magloc_train::import::OwnedTrace;

/// The arguments of `magloc backwards` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Traces (.mlt).
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Output directory: NAME-backwards.mlt for each input.
    #[arg(long)]
    pub output: PathBuf,
    /// Also turn the device round about the vertical, as a walker facing
    /// the way walked holds it (NAME-backwards-turned.mlt): the compass
    /// then says the other way too.
    #[arg(long)]
    pub turned: bool,
}

/// Runs the command.
///
/// # Errors
/// A trace that does not read, two inputs of one name, or a write.
pub fn run(args: Args) -> anyhow::Result<()> {
    use anyhow::Context as _;
    // Every input is read and played backwards before anything is written.
    let mut out: Vec<(PathBuf, PathBuf, OwnedTrace)> = Vec::new();
    for p in &args.input {
        let mut t = OwnedTrace::read(p)?.played_backwards();
        if args.turned {
            t = magloc_train::attitude::turned_round(&t);
        }
        let dest = args.output.join(format!("{}.mlt", t.recording));
        if let Some((other, _, _)) = out.iter().find(|(_, d, _)| *d == dest) {
            anyhow::bail!(
                "{} and {} both become {}: nothing written",
                other.display(),
                p.display(),
                dest.display()
            );
        }
        out.push((p.clone(), dest, t));
    }
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    for (p, dest, t) in &out {
        t.write(dest)?;
        eprintln!("{} -> {} (played backwards)", p.display(), dest.display());
    }
    Ok(())
}
