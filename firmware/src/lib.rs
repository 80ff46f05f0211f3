//! The magloc application, the same on every board: the sensors over an
//! `embedded_hal::i2c::I2c` bus, the weights from their flash slot, and the
//! shared pipeline (`magloc_shared::pipeline::locator`) from readings to positions.
//! It runs in real time ([`app`], RTIC 2): a sampling task on SysTick reads
//! the sensors into a queue, the pipeline empties it in `idle` and sleeps
//! (WFI) when it is empty; [`clock`] is TIM2. A board's binary supplies the
//! RTIC `init` and the [`app::Source`] of readings: `src/main.rs` the QEMU
//! board (sensors replayed from a recorded trace in virtual time),
//! `src/bin/nucleo.rs` the NUCLEO-F401RE with an X-NUCLEO-IKS01A2.
#![no_std]

#[cfg(target_os = "none")]
pub mod app;
#[cfg(target_os = "none")]
pub mod clock;
#[cfg(target_os = "none")]
pub mod cycles;
#[cfg(target_os = "none")]
pub mod qemu_flash;
pub mod sensors;
pub mod slot;
#[cfg(target_os = "none")]
pub mod stack;

/// The peripheral access crate of the NUCLEO-F401RE's STM32F401 (the one
/// stm32f4xx-hal uses), on both boards: what magloc uses of it (TIM2 at
/// 0x4000_0000, SysTick, the interrupt table RTIC binds) is the same on
/// the STM32F405 QEMU's `netduinoplus2` emulates.
pub use stm32f4::stm32f401 as pac;

/// Position updates are logged with their raw IEEE-754 bits, so that the
/// host compares them exactly (`magloc qemu` parses this line); a position
/// from a window that restarted after a gap in the readings is marked
/// `degraded`; with a barometer, the height above the walk's start follows
/// the position, and the floor where the weights name the building's. `reading` counts every reading the sensors were asked for
/// (the pipeline's own index skips those it was not given).
pub fn report_fix(reading: u32, fix: &magloc_shared::pipeline::locator::Fix, degraded: bool) {
    // The line `magloc_shared::board::contract::FixLine::parse` reads on the host.
    let line = magloc_shared::board::contract::FixLine {
        reading,
        position: fix.position,
        height_m: fix.height_m,
        floor: fix.floor,
        unmapped: fix.unmapped,
        degraded,
    };
    let [x, y] = line.bits();
    let (k, [px, py], end) = (line.reading, line.position, line.suffix());
    match (line.height_m, line.floor) {
        (None, None) => defmt::println!(
            "fix {=u32} {=f32} {=f32} bits {=u32:08x} {=u32:08x}{=str}",
            k,
            px,
            py,
            x,
            y,
            end
        ),
        (Some(h), None) => defmt::println!(
            "fix {=u32} {=f32} {=f32} bits {=u32:08x} {=u32:08x} height {=f32} {=u32:08x}{=str}",
            k,
            px,
            py,
            x,
            y,
            h,
            h.to_bits(),
            end
        ),
        (None, Some(f)) => defmt::println!(
            "fix {=u32} {=f32} {=f32} bits {=u32:08x} {=u32:08x} floor {=i16}{=str}",
            k,
            px,
            py,
            x,
            y,
            f,
            end
        ),
        (Some(h), Some(f)) => defmt::println!(
            "fix {=u32} {=f32} {=f32} bits {=u32:08x} {=u32:08x} height {=f32} {=u32:08x} floor {=i16}{=str}",
            k,
            px,
            py,
            x,
            y,
            h,
            h.to_bits(),
            f,
            end
        ),
    }
}
