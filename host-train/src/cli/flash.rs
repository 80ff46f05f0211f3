//! `magloc flash`: Write a weight file into a board's inactive slot (A/B):
//! erase, program page by page, verify, and activate by writing its header
//! last. Through a debug probe (probe-rs), or into a QEMU flash image.

use std::path::PathBuf;

/// The arguments of `magloc flash` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Weight file (from magloc export or magloc align).
    #[arg(long)]
    pub weights: PathBuf,
    /// probe-rs chip name of the board behind the probe (STM32F401RETx
    /// for the NUCLEO-F401RE, whose slot layout is used).
    #[arg(long)]
    pub chip: Option<String>,
    /// Write the QEMU board's flash image (both slots) here instead.
    #[arg(long)]
    pub qemu_image: Option<PathBuf>,
    /// The QEMU image to update (default: both slots erased).
    #[arg(long)]
    pub from: Option<PathBuf>,
    /// Print what would be written where, and write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Public key file(s) the board trusts (default: the list this
    /// checkout's firmware is built with, firmware/keys/trusted.pub). A
    /// file not signed by one of them is refused before any flash is
    /// touched.
    #[arg(long)]
    pub key: Vec<PathBuf>,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        weights,
        chip,
        qemu_image,
        from,
        dry_run,
        key,
    } = args;
    run_flash(
        &key,
        &weights,
        chip.as_deref(),
        qemu_image.as_deref(),
        from.as_deref(),
        dry_run,
    )
}

fn run_flash(
    keys: &[PathBuf],
    weights: &std::path::Path,
    chip: Option<&str>,
    qemu_image: Option<&std::path::Path>,
    from: Option<&std::path::Path>,
    dry_run: bool,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use magloc_train::flash::{NUCLEO_F401RE, QEMU_BOARD};
    // Refuse what the board would refuse, before touching any flash: the
    // signature first.
    let keys = if keys.is_empty() {
        vec![magloc_train::keys::checkout_trusted_list()]
    } else {
        keys.to_vec()
    };
    let trusted = magloc_train::keys::read_public(&keys)?;
    let file = std::fs::read(weights).with_context(|| format!("reading {}", weights.display()))?;
    let s = magloc_shared::format::signature::verify(&file, &trusted).map_err(|e| {
        anyhow::anyhow!(
            "{}: {e}; nothing written (sign it with magloc sign or export --sign)",
            weights.display()
        )
    })?;
    println!(
        "{}: signed by key {} for release {}",
        weights.display(),
        s.key,
        s.release
    );
    let q = magloc_train::inference::QuantModel::from_file(weights, file.clone())?;
    let w = q.weights();
    magloc_shared::pipeline::locator::BoardLocator::new(w.clone())
        .with_context(|| format!("{}: does not fit the board", weights.display()))?;
    anyhow::ensure!(
        w.self_test.is_some(),
        "{}: carries no self-test (export it with this magloc)",
        weights.display()
    );
    match (qemu_image, chip) {
        (Some(out), None) => {
            let layout = QEMU_BOARD;
            let mut image = match from {
                Some(p) => std::fs::read(p).with_context(|| format!("reading {}", p.display()))?,
                None => layout.erased(),
            };
            anyhow::ensure!(
                image.len() == layout.erased().len(),
                "{}: {} bytes, a QEMU slot image has {}",
                from.map_or("image".into(), |p| p.display().to_string()),
                image.len(),
                layout.erased().len()
            );
            if let Some(p) = from {
                layout
                    .check_image(&image)
                    .with_context(|| format!("{}; nothing written", p.display()))?;
            }
            let plan = layout.plan(&image, &q.file)?;
            print!("{}", layout.describe(&plan));
            if dry_run {
                println!("dry run: nothing written");
                return Ok(());
            }
            layout.apply_all(&mut image, &plan.steps);
            magloc_train::atomic::write_atomically(out, |f| Ok(f.write_all(&image)?))?;
            println!(
                "{} -> {} (load it with -device {})",
                weights.display(),
                out.display(),
                layout.loader_arg(out)
            );
            Ok(())
        }
        (None, Some(chip)) => flash_probe(&NUCLEO_F401RE, chip, &q.file, dry_run),
        (Some(_), Some(_)) => anyhow::bail!("give --chip or --qemu-image, not both"),
        (None, None) => {
            anyhow::bail!("give --chip CHIP (a board behind a debug probe) or --qemu-image OUT")
        }
    }
}

#[cfg(feature = "probe")]
fn flash_probe(
    layout: &magloc_train::flash::Layout,
    chip: &str,
    file: &[u8],
    dry_run: bool,
) -> anyhow::Result<()> {
    // The slots' current state is read from the board, so that the plan
    // writes the one not in service.
    let image = magloc_train::flash::read_slots(layout, chip)?;
    let plan = layout.plan(&image, file)?;
    print!("{}", layout.describe(&plan));
    if dry_run {
        println!("dry run: nothing written");
        return Ok(());
    }
    magloc_train::flash::program(layout, chip, &plan, true)?;
    println!("written and verified; the board uses it from its next boot (after its self-test)");
    Ok(())
}

#[cfg(not(feature = "probe"))]
fn flash_probe(_: &magloc_train::flash::Layout, _: &str, _: &[u8], _: bool) -> anyhow::Result<()> {
    anyhow::bail!("this magloc was built without the `probe` feature (probe-rs, for a board behind a debug probe): use --qemu-image, or run it as `cargo run --release --features probe --bin magloc -- flash ...`")
}
