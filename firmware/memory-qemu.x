/* STM32F405RG as QEMU's netduinoplus2 models it: 1 MiB flash, 128 KiB SRAM
   (SRAM1 112 KiB + SRAM2 16 KiB, contiguous). The 64 KiB CCM is not used.
   The last two flash sectors (10 and 11, 128 KiB each) are the weight
   slots A and B (magloc_shared::slots: a header written last, then a weight
   file, docs/weight-format.md). Sector 9 (128 KiB) is the release store
   (magloc_shared::format::release: the highest release confirmed, records
   appended, never erased). QEMU models flash as read-only, so on this board
   the store is a host file standing in for the sector (firmware
   src/qemu_flash.rs); the region stays reserved so that the layout is the
   real chip's. */
MEMORY
{
  FLASH  : ORIGIN = 0x08000000, LENGTH = 640K
  RELEASE : ORIGIN = 0x080A0000, LENGTH = 128K
  SLOT_A : ORIGIN = 0x080C0000, LENGTH = 128K
  SLOT_B : ORIGIN = 0x080E0000, LENGTH = 128K
  RAM    : ORIGIN = 0x20000000, LENGTH = 128K
}

_slot_a_start = ORIGIN(SLOT_A);
_slot_b_start = ORIGIN(SLOT_B);
_slot_len = LENGTH(SLOT_A);
_release_start = ORIGIN(RELEASE);
_release_len = LENGTH(RELEASE);
