//! Writing weights to a board's two slots (`magloc flash`): the layout
//! (where the slots are, how flash is erased and programmed), the plan of an
//! update (erase the inactive slot, program the file a page at a time,
//! program the header last), and applying it to a flash image (the QEMU
//! board's, and the tests' every-intermediate-state images) or, through
//! probe-rs, to a real board.

use std::path::Path;

use anyhow::{bail, Result};
use magloc_shared::format::slots::{self, Header, BODY_OFFSET};

/// A board's slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Board name.
    pub name: &'static str,
    /// probe-rs chip name.
    pub chip: &'static str,
    /// Start addresses of slots A and B (each one erase sector).
    pub slots: [u64; 2],
    /// Bytes per slot.
    pub slot_len: usize,
    /// Bytes programmed per step (a write cut between steps is a state the
    /// tests boot).
    pub page: usize,
}

/// The QEMU board (`firmware/memory-qemu.x`), its slots [`slots::QEMU_BOARD`].
pub const QEMU_BOARD: Layout = Layout::of(
    "netduinoplus2 (QEMU)",
    "STM32F405RGTx",
    slots::QEMU_BOARD,
    16 * 1024,
);

/// The NUCLEO-F401RE (`firmware/memory-nucleo.x`), its slots
/// [`slots::NUCLEO_F401RE`].
pub const NUCLEO_F401RE: Layout = Layout::of(
    "NUCLEO-F401RE",
    "STM32F401RETx",
    slots::NUCLEO_F401RE,
    16 * 1024,
);

/// One flash operation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Step {
    /// Erase a slot (to 0xFF).
    Erase {
        /// 0 = A, 1 = B.
        slot: usize,
    },
    /// Program bytes at an address.
    Program {
        /// Absolute address.
        addr: u64,
        /// The bytes.
        bytes: Vec<u8>,
    },
}

/// What an update does.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The slot written (the one not in service).
    pub slot: usize,
    /// Its new sequence number.
    pub sequence: u32,
    /// The slot in service now, with its sequence.
    pub current: Option<(usize, u32)>,
    /// The operations, in order; the header is the last.
    pub steps: Vec<Step>,
}

impl Layout {
    /// A board named `name` (`chip` for probe-rs) with the slots of `map`,
    /// programmed `page` bytes at a time.
    pub const fn of(
        name: &'static str,
        chip: &'static str,
        map: slots::SlotMap,
        page: usize,
    ) -> Self {
        Layout {
            name,
            chip,
            slots: [map.starts[0] as u64, map.starts[1] as u64],
            slot_len: map.len as usize,
            page,
        }
    }

    /// Both slots erased, as one image from slot A's start.
    pub fn erased(&self) -> Vec<u8> {
        vec![0xFF; (self.slots[1] - self.slots[0]) as usize + self.slot_len]
    }

    /// The slot's bytes in an image from [`Layout::erased`].
    pub fn slot<'a>(&self, image: &'a [u8], slot: usize) -> &'a [u8] {
        let at = (self.slots[slot] - self.slots[0]) as usize;
        &image[at..at + self.slot_len]
    }

    /// The header of each slot whose header and file CRC are valid (what
    /// the board would consider; whether the file decodes is the board's
    /// concern).
    pub fn headers(&self, image: &[u8]) -> [Option<Header>; 2] {
        [0, 1].map(|i| {
            let s = self.slot(image, i);
            let h = Header::parse(s).ok()?;
            let body = s.get(BODY_OFFSET..BODY_OFFSET + h.length as usize)?;
            (magloc_shared::format::crc::crc32(body) == h.crc).then_some(h)
        })
    }

    /// Refuses an image with a slot that is neither erased flash (every
    /// byte 0xFF) nor a slot with a valid header and CRC: not a flash image
    /// of these slots (random bytes, another firmware's flash, a torn
    /// write), which an update would pass off as empty.
    ///
    /// # Errors
    /// As said, naming the slot.
    pub fn check_image(&self, image: &[u8]) -> Result<()> {
        let heads = self.headers(image);
        for (i, h) in heads.iter().enumerate() {
            let s = self.slot(image, i);
            if h.is_none() && s.iter().any(|&b| b != 0xFF) {
                let why = match Header::parse(s) {
                    Ok(_) => {
                        "a slot header whose file's CRC does not match (a torn or damaged write)"
                    }
                    Err(_) => "neither erased flash nor a slot header",
                };
                bail!(
                    "slot {} (at {:#x}) holds {why}: not a {} flash image of magloc's slots",
                    ["A", "B"][i],
                    self.slots[i],
                    self.name
                );
            }
        }
        Ok(())
    }

    /// The signed release of each slot whose header and CRC are valid (0
    /// for an unsigned file; the signature is the board's to verify).
    pub fn releases(&self, image: &[u8]) -> [Option<u32>; 2] {
        let heads = self.headers(image);
        [0, 1].map(|i| {
            let h = heads[i]?;
            let s = self.slot(image, i);
            let body = &s[BODY_OFFSET..BODY_OFFSET + h.length as usize];
            Some(magloc_shared::format::signature::split(body).map_or(0, |x| x.release))
        })
    }

    /// The update that writes `file` into the slot not in service (the
    /// board's choice: the higher release, then sequence; A when neither
    /// holds a file), with the next sequence number.
    ///
    /// # Errors
    /// A file that does not fit a slot, or whose release is below the one
    /// in service (the board would refuse it as a rollback).
    pub fn plan(&self, image: &[u8], file: &[u8]) -> Result<Plan> {
        self.plan_with(image, file, true)
    }

    /// [`Layout::plan`] without its release check: the update anyone with
    /// a probe could write (the tests' rollback attempts, which the board
    /// must refuse itself).
    ///
    /// # Errors
    /// A file that does not fit a slot.
    pub fn plan_unchecked(&self, image: &[u8], file: &[u8]) -> Result<Plan> {
        self.plan_with(image, file, false)
    }

    fn plan_with(&self, image: &[u8], file: &[u8], check_release: bool) -> Result<Plan> {
        if BODY_OFFSET + file.len() > self.slot_len {
            bail!(
                "the weight file ({} bytes) does not fit a {} KiB slot",
                file.len(),
                self.slot_len / 1024
            );
        }
        let heads = self.headers(image);
        let releases = self.releases(image);
        let in_service = (0..2)
            .filter_map(|i| heads[i].map(|h| (i, releases[i].unwrap_or(0), h.sequence)))
            .max_by_key(|&(_, r, s)| (r, s));
        let release = magloc_shared::format::signature::split(file).map_or(0, |x| x.release);
        if let Some((i, r, _)) = in_service.filter(|_| check_release) {
            if release < r {
                bail!(
                    "release {release} is older than release {r} in slot {}: the board would refuse it as a rollback (sign it with a higher --release)",
                    ["A", "B"][i]
                );
            }
        }
        let current = in_service.map(|(i, _, s)| (i, s));
        let slot = match current {
            Some((i, _)) => 1 - i,
            None => 0,
        };
        let sequence = heads
            .iter()
            .flatten()
            .map(|h| h.sequence)
            .max()
            .map_or(1, |s| s.wrapping_add(1));
        let whole = slots::image(file, sequence);
        let base = self.slots[slot];
        let mut steps = vec![Step::Erase { slot }];
        for (k, chunk) in whole[BODY_OFFSET..].chunks(self.page).enumerate() {
            steps.push(Step::Program {
                addr: base + (BODY_OFFSET + k * self.page) as u64,
                bytes: chunk.to_vec(),
            });
        }
        steps.push(Step::Program {
            addr: base,
            bytes: whole[..slots::HEADER_LEN].to_vec(),
        });
        Ok(Plan {
            slot,
            sequence,
            current,
            steps,
        })
    }

    /// Applies one step to an image (flash programming only clears bits).
    pub fn apply(&self, image: &mut [u8], step: &Step) {
        match step {
            Step::Erase { slot } => {
                let at = (self.slots[*slot] - self.slots[0]) as usize;
                image[at..at + self.slot_len].fill(0xFF);
            }
            Step::Program { addr, bytes } => {
                let at = (addr - self.slots[0]) as usize;
                for (d, s) in image[at..at + bytes.len()].iter_mut().zip(bytes) {
                    *d &= *s;
                }
            }
        }
    }

    /// Applies every step.
    pub fn apply_all(&self, image: &mut [u8], steps: &[Step]) {
        for s in steps {
            self.apply(image, s);
        }
    }

    /// The QEMU `-device loader` argument that puts `image` at slot A.
    pub fn loader_arg(&self, image: &Path) -> String {
        format!("loader,file={},addr={:#x}", image.display(), self.slots[0])
    }

    /// A human-readable account of `plan`.
    pub fn describe(&self, plan: &Plan) -> String {
        let names = ["A", "B"];
        let mut s = format!(
            "{}: slot {} at {:#010x} gets sequence {}{}\n",
            self.name,
            names[plan.slot],
            self.slots[plan.slot],
            plan.sequence,
            match plan.current {
                Some((i, q)) => format!(
                    " (slot {} with sequence {} stays in service until the header is written)",
                    names[i], q
                ),
                None => " (neither slot holds weights now)".into(),
            }
        );
        for st in &plan.steps {
            match st {
                Step::Erase { slot } => s.push_str(&format!(
                    "  erase  {:#010x}..{:#010x}\n",
                    self.slots[*slot],
                    self.slots[*slot] + self.slot_len as u64
                )),
                Step::Program { addr, bytes } => s.push_str(&format!(
                    "  write  {:#010x}..{:#010x} ({} bytes)\n",
                    addr,
                    addr + bytes.len() as u64,
                    bytes.len()
                )),
            }
        }
        s
    }
}

/// Opens the first debug probe and attaches to `chip`.
#[cfg(feature = "probe")]
fn attach(chip: &str) -> Result<probe_rs::Session> {
    use anyhow::Context as _;
    use probe_rs::probe::list::Lister;
    use probe_rs::Permissions;
    let registry = probe_rs::config::Registry::from_builtin_families();
    let target = registry
        .get_target_by_name(chip)
        .map_err(|e| anyhow::anyhow!("--chip {chip:?}: unknown chip ({e})"))?;
    let lister = Lister::new();
    let probes = lister.list_all();
    let Some(info) = probes.first() else {
        bail!("no debug probe found (is the board connected by USB, and its ST-LINK/J-Link/CMSIS-DAP probe visible?)");
    };
    let probe = info.open().context("opening the debug probe")?;
    probe
        .attach_with_registry(target, Permissions::default(), &registry)
        .with_context(|| format!("attaching to {chip}"))
}

/// Both slots as they are on the board, as one image.
///
/// # Errors
/// [`program`]'s probe errors.
#[cfg(feature = "probe")]
pub fn read_slots(layout: &Layout, chip: &str) -> Result<Vec<u8>> {
    use anyhow::Context as _;
    use probe_rs::MemoryInterface;
    let mut session = attach(chip)?;
    let mut image = layout.erased();
    session
        .core(0)
        .context("the core")?
        .read(layout.slots[0], &mut image)
        .context("reading the slots")?;
    Ok(image)
}

/// Runs `plan` on a real board through a debug probe: erase and program
/// with probe-rs' flash loader, read every step back to verify it, the
/// header last.
///
/// # Errors
/// No probe, an unknown chip, a failed write or a read-back mismatch.
#[cfg(feature = "probe")]
pub fn program(layout: &Layout, chip: &str, plan: &Plan, progress: bool) -> Result<()> {
    use anyhow::Context as _;
    use probe_rs::flashing::DownloadOptions;
    use probe_rs::MemoryInterface;
    let mut session = attach(chip)?;
    let bar = progress.then(|| indicatif::ProgressBar::new(plan.steps.len() as u64));
    for step in &plan.steps {
        let Step::Program { addr, bytes } = step else {
            continue; // probe-rs erases the sectors it programs
        };
        let mut loader = session.target().flash_loader();
        loader
            .add_data(*addr, bytes)
            .with_context(|| format!("staging {} bytes at {addr:#x}", bytes.len()))?;
        let mut opts = DownloadOptions::default();
        // The header shares the slot's sector with the file: keep the file.
        opts.keep_unwritten_bytes = true;
        opts.verify = true;
        loader
            .commit(&mut session, opts)
            .with_context(|| format!("writing {addr:#x}"))?;
        let mut back = vec![0u8; bytes.len()];
        session
            .core(0)
            .context("the core")?
            .read(*addr, &mut back)
            .context("reading back")?;
        if &back != bytes {
            bail!("read-back of {addr:#x} differs from what was written");
        }
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish();
    }
    let _ = layout;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_update_writes_the_other_slot_header_last() {
        let l = QEMU_BOARD;
        let mut image = l.erased();
        let first = l.plan(&image, &[1u8; 1000]).unwrap();
        assert_eq!((first.slot, first.sequence, first.current), (0, 1, None));
        assert!(
            matches!(first.steps.last(), Some(Step::Program { addr, .. }) if *addr == l.slots[0])
        );
        l.apply_all(&mut image, &first.steps);
        assert_eq!(l.headers(&image)[0].map(|h| h.sequence), Some(1));
        let second = l.plan(&image, &[2u8; 40_000]).unwrap();
        assert_eq!(
            (second.slot, second.sequence, second.current),
            (1, 2, Some((0, 1)))
        );
        // 40 000 bytes in 16 KiB pages: erase, 3 pages, header.
        assert_eq!(second.steps.len(), 5);
        assert!(l.plan(&image, &vec![0u8; 200_000]).is_err());
    }
}
