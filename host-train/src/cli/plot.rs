//! `magloc plot`: Draw a trace's ground-truth path coloured by |m|, or a
//! simulated building's field map (PNG).

use std::path::PathBuf;

use magloc_train::import::OwnedTrace;

/// The arguments of `magloc plot` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// A trace with ground-truth positions.
    #[arg(
        long,
        conflicts_with = "building",
        required_unless_present = "building"
    )]
    pub trace: Option<PathBuf>,
    /// A simulation's building.json.
    #[arg(long)]
    pub building: Option<PathBuf>,
    /// PNG to write.
    #[arg(long)]
    pub output: PathBuf,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        trace,
        building,
        output,
    } = args;
    match (trace, building) {
        (Some(path), _) => {
            let mut t = OwnedTrace::read(&path)?;
            let bad = t.drop_unphysical();
            if bad.any() {
                eprintln!(
                    "warning: {}: unphysical readings left out of the picture ({bad})",
                    path.display()
                );
            }
            magloc_train::plot::trace_path(&t, &output)
        }
        (None, Some(b)) => magloc_train::sim::read_building(&b)
            .and_then(|b| magloc_train::plot::field_map(&b, &[], &output)),
        (None, None) => unreachable!("clap requires one of them"),
    }
}
