//! `magloc survey-check`: whether a config's survey makes a map good enough
//! to flash ([`magloc_train::workflow::survey`]): the places one walk
//! alone made, each survey walk located on a map of the others, and the
//! floor plan's walkable floor no place is near, with a picture.

use std::path::PathBuf;

use anyhow::{bail, Context as _};

/// The arguments of `magloc survey-check` (its help is the variant's in
/// [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// A config: its training recordings are the survey.
    #[arg(long)]
    pub config: PathBuf,
    /// Locate the walks with the config's place filter parameters, not
    /// with those chosen on the survey as `magloc export` chooses them
    /// (quicker).
    #[arg(long)]
    pub no_fit: bool,
    /// Also write the report (`survey-check.txt`) and the map of places
    /// over the floor plan (`survey-check.png`) here.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Exit with an error where the survey is thin (for scripts and CI).
    #[arg(long)]
    pub strict: bool,
}

/// Runs the command.
///
/// # Errors
/// The config's, the recordings', the check's; with `--strict`, a thin
/// survey.
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = magloc_train::config::Config::read(&args.config)?;
    let (train, _) = magloc_train::split::load_split(&cfg)?;
    let check = magloc_train::workflow::survey::check(&cfg, &train, !args.no_fit)
        .with_context(|| format!("{}", args.config.display()))?;
    let mut text = format!("{}: {} survey recordings\n", cfg.name, train.len());
    for l in check.lines() {
        text.push_str(&l);
        text.push('\n');
    }
    print!("{text}");
    if let Some(dir) = &args.output {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        magloc_train::atomic::write_atomically(&dir.join("survey-check.txt"), |f| {
            Ok(f.write_all(text.as_bytes())?)
        })?;
        magloc_train::plot::survey_map(&check, &dir.join("survey-check.png"))?;
    }
    let found = check.findings();
    if args.strict && !found.is_empty() {
        bail!(
            "{}: the survey is thin ({} finding{})",
            args.config.display(),
            found.len(),
            if found.len() == 1 { "" } else { "s" }
        );
    }
    Ok(())
}
