/* STM32F401RE (NUCLEO-F401RE): 512 KiB flash (sectors 0-3 16 KiB each,
   sector 4 64 KiB, sectors 5-7 128 KiB each), 96 KiB SRAM.
   - Sector 0: the vector table (cortex-m-rt's .vector_table, at the reset
     address).
   - Sector 1 (16 KiB): the release store (magloc_shared::format::release:
     the highest release confirmed, 8-byte records appended, never erased:
     2,048 raises), written through stm32f4xx-hal's flash driver. Nothing
     the linker places is in it, so flashing the firmware (which erases the
     sectors it writes) keeps it.
   - Sectors 2-5 (224 KiB): the code, read-only data and the initial values
     of RAM (cortex-m-rt's _stext: .text starts there, not after the vector
     table).
   - Sectors 6 and 7: the weight slots A and B. */
MEMORY
{
  FLASH  : ORIGIN = 0x08000000, LENGTH = 256K
  RELEASE : ORIGIN = 0x08004000, LENGTH = 16K
  SLOT_A : ORIGIN = 0x08040000, LENGTH = 128K
  SLOT_B : ORIGIN = 0x08060000, LENGTH = 128K
  RAM    : ORIGIN = 0x20000000, LENGTH = 96K
}

_stext = ORIGIN(RELEASE) + LENGTH(RELEASE);
_slot_a_start = ORIGIN(SLOT_A);
_slot_b_start = ORIGIN(SLOT_B);
_slot_len = LENGTH(SLOT_A);
_release_start = ORIGIN(RELEASE);
_release_len = LENGTH(RELEASE);
