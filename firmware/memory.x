/* STM32F405RG as QEMU's netduinoplus2 models it: 1 MiB flash, 128 KiB SRAM
   (SRAM1 112 KiB + SRAM2 16 KiB, contiguous). The 64 KiB CCM is not used.
   The last two flash sectors (10 and 11, 128 KiB each) are the weight
   slots A and B (magloc_shared::slots: a header written last, then a weight
   file, docs/weight-format.md). */
MEMORY
{
  FLASH  : ORIGIN = 0x08000000, LENGTH = 768K
  SLOT_A : ORIGIN = 0x080C0000, LENGTH = 128K
  SLOT_B : ORIGIN = 0x080E0000, LENGTH = 128K
  RAM    : ORIGIN = 0x20000000, LENGTH = 128K
}

_slot_a_start = ORIGIN(SLOT_A);
_slot_b_start = ORIGIN(SLOT_B);
_slot_len = LENGTH(SLOT_A);
