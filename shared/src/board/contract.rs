//! The board/host contract, defined once: the line the board logs for each
//! position (the firmware writes it with [`FixLine`]'s parts, `magloc qemu`
//! and the tests read it with [`FixLine::parse`]), and the arguments the
//! QEMU board takes on its semihosting command line (the host writes them
//! with [`board_argv`], the firmware reads them with [`BoardArg::parse`]).
//! The flash slots' layout is [`crate::format::slots`]'s.

use crate::board::replay::Fault;

/// The program name the QEMU board's command line starts with.
pub const PROGRAM: &str = "magloc-firmware";

/// One position as the board logs it:
/// `fix READING X Y bits XXXXXXXX YYYYYYYY[ height H HHHHHHHH][ floor F][ unmapped][ degraded]`,
/// READING the index of the reading that ended the window (counted from
/// the first reading fed), X Y the position in metres for people, and the
/// two hexadecimal words its exact bits (what the host compares); with a
/// barometer, H the height above the walk's start in metres and its bits;
/// where the weights name the building's floors, F the floor, and
/// `unmapped` where the weights hold no map of it (the position is the
/// steps' alone).
/// The firmware's defmt format strings are
/// `"fix {=u32} {=f32} {=f32} bits {=u32:08x} {=u32:08x}{=str}"` and the
/// same with ` height {=f32} {=u32:08x}`, ` floor {=i16}` or both before
/// the suffix, with [`FixLine::bits`] and [`FixLine::suffix`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixLine {
    /// Index of the reading that ended the window.
    pub reading: u32,
    /// The position, metres.
    pub position: [f32; 2],
    /// The barometer's height above the walk's start, metres.
    pub height_m: Option<f32>,
    /// The floor.
    pub floor: Option<i16>,
    /// The floor has no map: the position is dead reckoning by steps.
    pub unmapped: bool,
    /// Its window has a hole where readings were dropped
    /// ([`crate::pipeline::health::Health::fix`]).
    pub degraded: bool,
}

impl FixLine {
    /// Every fix line starts with it.
    pub const PREFIX: &'static str = "fix ";
    /// What ends a degraded fix's line.
    pub const DEGRADED: &'static str = " degraded";
    /// What says a fix is on a floor without a map.
    pub const UNMAPPED: &'static str = " unmapped";
    /// Both.
    const UNMAPPED_DEGRADED: &'static str = " unmapped degraded";

    /// The position's bits, x then y.
    pub fn bits(&self) -> [u32; 2] {
        [self.position[0].to_bits(), self.position[1].to_bits()]
    }

    /// [`FixLine::UNMAPPED`], [`FixLine::DEGRADED`], both, or nothing.
    pub fn suffix(&self) -> &'static str {
        match (self.unmapped, self.degraded) {
            (false, false) => "",
            (false, true) => Self::DEGRADED,
            (true, false) => Self::UNMAPPED,
            (true, true) => Self::UNMAPPED_DEGRADED,
        }
    }

    /// The fix a board's log line holds, or `None` for any other line (or a
    /// malformed fix line). The position comes from its bits.
    pub fn parse(line: &str) -> Option<FixLine> {
        let rest = line.strip_prefix(Self::PREFIX)?;
        let mut f = rest.split_whitespace();
        let reading = f.next()?.parse().ok()?;
        let (_x, _y) = (f.next()?, f.next()?);
        if f.next()? != "bits" {
            return None;
        }
        let bits = |w: Option<&str>| u32::from_str_radix(w?, 16).ok().map(f32::from_bits);
        let position = [bits(f.next())?, bits(f.next())?];
        let mut next = f.next();
        let mut height_m = None;
        if next == Some("height") {
            let _h = f.next()?;
            height_m = Some(bits(f.next())?);
            next = f.next();
        }
        let mut floor = None;
        if next == Some("floor") {
            floor = Some(f.next()?.parse().ok()?);
            next = f.next();
        }
        let unmapped = next == Some("unmapped");
        if unmapped {
            next = f.next();
        }
        let degraded = match next {
            None => false,
            Some("degraded") => true,
            Some(_) => return None,
        };
        if f.next().is_some() {
            return None;
        }
        Some(FixLine {
            reading,
            position,
            height_m,
            floor,
            unmapped,
            degraded,
        })
    }
}

/// The faults the replayer injects, by the names the command line gives them.
pub const FAULTS: [(Fault, &str); 5] = [
    (Fault::Bus, "bus"),
    (Fault::NotReady, "notready"),
    (Fault::Stuck, "stuck"),
    (Fault::Saturate, "saturate"),
    (Fault::Zero, "zero"),
];

/// A fault injected from reading `first` (counted after the skipped ones)
/// for `count` readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultSpan {
    /// What goes wrong.
    pub fault: Fault,
    /// The first reading it hits.
    pub first: u32,
    /// How many readings.
    pub count: u32,
}

impl FaultSpan {
    /// `KIND@FIRST+COUNT`, KIND a name of [`FAULTS`].
    pub fn parse(s: &str) -> Option<FaultSpan> {
        let (kind, range) = s.split_once('@')?;
        let (first, count) = range.split_once('+')?;
        let fault = FAULTS.iter().find(|(_, n)| *n == kind)?.0;
        Some(FaultSpan {
            fault,
            first: first.parse().ok()?,
            count: count.parse().ok()?,
        })
    }

    /// Whether reading `k` is hit.
    pub fn covers(&self, k: u32) -> bool {
        (self.first..self.first.saturating_add(self.count)).contains(&k)
    }
}

/// One argument of the QEMU board's command line (after [`PROGRAM`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoardArg<'a> {
    /// `skip=N`: readings of the trace not fed (before the planned start).
    Skip(u32),
    /// `start=XXXXXXXX:YYYYYYYY`: the start position's bits.
    Start([f32; 2]),
    /// `start=none`: no start position at all.
    NoStart,
    /// `faults=SPAN;SPAN;...`: faults to inject ([`FaultSpan::parse`] each,
    /// through [`BoardArg::faults`]).
    Faults(&'a str),
    /// `store=PATH`: the host file standing in for the release store's
    /// flash sector (QEMU's flash is read-only); [`store_arg`].
    Store(&'a str),
    /// `cut=N`: a power cut during the N-th byte written to the release
    /// store (counted from 1); [`cut_arg`].
    Cut(u32),
    /// `clock=HZ`: the processor clock of the board the QEMU board stands
    /// for (one instruction a cycle; [`DEFAULT_CLOCK_HZ`] without it):
    /// readings arrive at their recorded times on that clock; [`clock_arg`].
    Clock(u32),
    /// `floor=F`: the floor the walk starts on, where the weights name the
    /// building's floors ([`floor_arg`]).
    Floor(i16),
    /// Anything else: the trace's path.
    Trace(&'a str),
}

/// The `floor=` argument: the walk starts on floor `f`.
#[cfg(any(test, feature = "std"))]
pub fn floor_arg(f: i16) -> std::string::String {
    std::format!("floor={f}")
}

/// The `store=` argument for `path`.
#[cfg(any(test, feature = "std"))]
pub fn store_arg(path: &str) -> std::string::String {
    std::format!("store={path}")
}

/// The clock the QEMU board models without `clock=`: the NUCLEO-F401RE's
/// 84 MHz.
pub const DEFAULT_CLOCK_HZ: u32 = 84_000_000;

/// The `clock=` argument: the QEMU board stands for a board at `hz`.
#[cfg(any(test, feature = "std"))]
pub fn clock_arg(hz: u32) -> std::string::String {
    std::format!("clock={hz}")
}

/// The `cut=` argument: power fails during the `n`-th byte the release
/// store writes.
#[cfg(any(test, feature = "std"))]
pub fn cut_arg(n: u32) -> std::string::String {
    std::format!("cut={n}")
}

impl<'a> BoardArg<'a> {
    /// The argument `a`, or `None` for a malformed `skip=` or `start=`.
    pub fn parse(a: &'a str) -> Option<BoardArg<'a>> {
        let hex = |s: &str| u32::from_str_radix(s.trim_start_matches("0x"), 16).ok();
        Some(if let Some(v) = a.strip_prefix("skip=") {
            BoardArg::Skip(v.parse().ok()?)
        } else if let Some(v) = a.strip_prefix("faults=") {
            BoardArg::Faults(v)
        } else if let Some(v) = a.strip_prefix("store=") {
            BoardArg::Store(v)
        } else if let Some(v) = a.strip_prefix("cut=") {
            BoardArg::Cut(v.parse().ok()?)
        } else if let Some(v) = a.strip_prefix("clock=") {
            BoardArg::Clock(v.parse().ok().filter(|&hz| hz > 0)?)
        } else if let Some(v) = a.strip_prefix("floor=") {
            BoardArg::Floor(v.parse().ok()?)
        } else if a == "start=none" {
            BoardArg::NoStart
        } else if let Some(v) = a.strip_prefix("start=") {
            let (x, y) = v.split_once(':')?;
            BoardArg::Start([f32::from_bits(hex(x)?), f32::from_bits(hex(y)?)])
        } else {
            BoardArg::Trace(a)
        })
    }

    /// The spans of a `faults=` list (`None` for a malformed one).
    pub fn faults(list: &str) -> impl Iterator<Item = Option<FaultSpan>> + '_ {
        list.split(';').map(FaultSpan::parse)
    }
}

/// Readings the board lost, as it logs them: `lost FIRST+COUNT (...)`,
/// FIRST the index of the first (counted as [`FixLine::reading`] is), COUNT
/// how many in a row. The pipeline took them as readings the sensors did
/// not give (a gap in its window); the host models the same readings by
/// treating them so. The firmware's defmt format string starts
/// `"lost {=u32}+{=u32}"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GapLine {
    /// Index of the first reading lost.
    pub first: u32,
    /// Readings lost in a row.
    pub count: u32,
}

impl GapLine {
    /// Every gap line starts with it.
    pub const PREFIX: &'static str = "lost ";

    /// The gap a board's log line holds, or `None` for any other line.
    pub fn parse(line: &str) -> Option<GapLine> {
        let rest = line.strip_prefix(Self::PREFIX)?;
        let span = rest.split_whitespace().next()?;
        let (first, count) = span.split_once('+')?;
        Some(GapLine {
            first: first.parse().ok()?,
            count: count.parse().ok()?,
        })
    }

    /// Whether reading `k` is in the gap.
    pub fn covers(&self, k: u32) -> bool {
        k >= self.first && k - self.first < self.count
    }
}

/// The start a board run is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoardStart {
    /// The weights' own (no `start=`).
    Default,
    /// This position (`start=XBITS:YBITS`).
    At([f32; 2]),
    /// None at all (`start=none`).
    Unknown,
}

/// The QEMU board's command line: [`PROGRAM`], the trace, and `skip`,
/// `start` and `faults` where given, as [`BoardArg::parse`] reads them.
#[cfg(any(test, feature = "std"))]
pub fn board_argv(
    trace: &str,
    skip: usize,
    start: BoardStart,
    faults: &[FaultSpan],
) -> std::vec::Vec<std::string::String> {
    use std::string::ToString;
    let mut argv = std::vec![PROGRAM.to_string(), trace.to_string()];
    if skip > 0 {
        argv.push(std::format!("skip={skip}"));
    }
    match start {
        BoardStart::Default => {}
        BoardStart::At(p) => argv.push(std::format!(
            "start={:08x}:{:08x}",
            p[0].to_bits(),
            p[1].to_bits()
        )),
        BoardStart::Unknown => argv.push("start=none".into()),
    }
    if !faults.is_empty() {
        let name = |f: Fault| FAULTS.iter().find(|(g, _)| *g == f).map_or("?", |x| x.1);
        let spans: std::vec::Vec<_> = faults
            .iter()
            .map(|s| std::format!("{}@{}+{}", name(s.fault), s.first, s.count))
            .collect();
        argv.push(std::format!("faults={}", spans.join(";")));
    }
    argv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fix_lines_parse_to_their_bits() {
        let p = FixLine::parse("fix 349 55.834053 9.173626 bits 425f5612 4112c72c").unwrap();
        assert_eq!(p.reading, 349);
        assert_eq!(p.bits(), [0x425f5612, 0x4112c72c]);
        assert!(!p.degraded);
        let d = FixLine::parse("fix 3 1 2 bits 3f800000 40000000 degraded").unwrap();
        assert!(d.degraded);
        assert!(!d.unmapped);
        let u = FixLine::parse("fix 3 1 2 bits 3f800000 40000000 floor -1 unmapped").unwrap();
        assert_eq!((u.floor, u.unmapped, u.degraded), (Some(-1), true, false));
        let ud =
            FixLine::parse("fix 3 1 2 bits 3f800000 40000000 floor -1 unmapped degraded").unwrap();
        assert_eq!((ud.unmapped, ud.degraded), (true, true));
        assert_eq!(ud.suffix(), " unmapped degraded");
        // The order is the contract's: unmapped before degraded, once.
        for bad in [
            "fix 3 1 2 bits 3f800000 40000000 degraded unmapped",
            "fix 3 1 2 bits 3f800000 40000000 unmapped unmapped",
        ] {
            assert_eq!(FixLine::parse(bad), None, "{bad}");
        }
        assert_eq!(d.position, [1.0, 2.0]);
        assert_eq!(d.suffix(), FixLine::DEGRADED);
        assert_eq!(d.height_m, None);
        let h = FixLine::parse("fix 3 1 2 bits 3f800000 40000000 height -3.5 c0600000").unwrap();
        assert_eq!((h.height_m, h.degraded), (Some(-3.5), false));
        let hd =
            FixLine::parse("fix 3 1 2 bits 3f800000 40000000 height 1 3f800000 degraded").unwrap();
        assert_eq!((hd.height_m, hd.degraded), (Some(1.0), true));
        let f =
            FixLine::parse("fix 3 1 2 bits 3f800000 40000000 height 1 3f800000 floor -2").unwrap();
        assert_eq!(
            (f.height_m, f.floor, f.degraded),
            (Some(1.0), Some(-2), false)
        );
        let f = FixLine::parse("fix 3 1 2 bits 3f800000 40000000 floor 0 degraded").unwrap();
        assert_eq!((f.height_m, f.floor, f.degraded), (None, Some(0), true));
        for bad in [
            "fix 1 2 3 bits 3f800000 40000000 height",
            "fix 1 2 3 bits 3f800000 40000000 height 1",
            "fix 1 2 3 bits 3f800000 40000000 height 1 zz",
            "fix 1 2 3 bits 3f800000 40000000 degraded height 1 3f800000",
            "fix 1 2 3 bits 3f800000 40000000 floor",
            "fix 1 2 3 bits 3f800000 40000000 floor x",
            "fix 1 2 3 bits 3f800000 40000000 floor 1 height 1 3f800000",
            "fix 1 2 3",
            "done: 3 readings",
            "fix 1 2 3 bits 3f800000",
            "fix 1 2 3 bitz 3f800000 40000000",
            "fix 1 2 3 bits 3f800000 40000000 late",
            "fix x 2 3 bits 3f800000 40000000",
        ] {
            assert!(FixLine::parse(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn the_hosts_command_line_is_what_the_board_reads() {
        let spans = [
            FaultSpan {
                fault: Fault::Bus,
                first: 20,
                count: 20,
            },
            FaultSpan {
                fault: Fault::Zero,
                first: 900,
                count: 30,
            },
        ];
        let start = [12.5f32, -3.25];
        let argv = board_argv("/tmp/t.mlt", 7, BoardStart::At(start), &spans);
        let none = board_argv("/tmp/t.mlt", 0, BoardStart::Unknown, &[]);
        assert_eq!(BoardArg::parse(&none[2]), Some(BoardArg::NoStart));
        assert_eq!(argv[0], PROGRAM);
        let args: std::vec::Vec<_> = argv[1..]
            .iter()
            .map(|a| BoardArg::parse(a).unwrap())
            .collect();
        assert_eq!(args[0], BoardArg::Trace("/tmp/t.mlt"));
        assert_eq!(args[1], BoardArg::Skip(7));
        assert_eq!(args[2], BoardArg::Start(start));
        let BoardArg::Faults(list) = args[3] else {
            panic!("{:?}", args[3])
        };
        let back: std::vec::Vec<_> = BoardArg::faults(list).map(Option::unwrap).collect();
        assert_eq!(back, spans);
        assert!(back[1].covers(929) && !back[1].covers(930));
        assert!(BoardArg::parse("skip=x").is_none());
        assert_eq!(
            BoardArg::parse(&store_arg("/tmp/r.bin")),
            Some(BoardArg::Store("/tmp/r.bin"))
        );
        assert_eq!(BoardArg::parse(&cut_arg(3)), Some(BoardArg::Cut(3)));
        assert!(BoardArg::parse("cut=-1").is_none());
        assert_eq!(
            BoardArg::parse(&clock_arg(84_000_000)),
            Some(BoardArg::Clock(84_000_000))
        );
        assert!(BoardArg::parse("clock=0").is_none());
        assert_eq!(BoardArg::parse(&floor_arg(-2)), Some(BoardArg::Floor(-2)));
        assert!(BoardArg::parse("floor=x").is_none() && BoardArg::parse("floor=40000").is_none());
        let g = GapLine::parse("lost 120+3 (the board fell behind, or read too late)").unwrap();
        assert_eq!(
            g,
            GapLine {
                first: 120,
                count: 3
            }
        );
        assert!(!g.covers(119) && g.covers(120) && g.covers(122) && !g.covers(123));
        assert!(GapLine::parse("lost readings: 0").is_none());
        assert!(GapLine::parse("fix 1 0 0 bits 0 0").is_none());
        assert!(BoardArg::parse("clock=84MHz").is_none());
        assert!(BoardArg::parse("start=1").is_none());
        assert!(BoardArg::faults("bus@1+2;melt@3+4").any(|s| s.is_none()));
    }
}
