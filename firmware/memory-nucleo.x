/* STM32F401RE (NUCLEO-F401RE): 512 KiB flash, 96 KiB SRAM. The last two
   flash sectors (6 and 7, 128 KiB each) are the weight slots A and B;
   sector 5 (128 KiB) is the release store (magloc_shared::format::release:
   the highest release confirmed, records appended, never erased), written
   through stm32f4xx-hal's flash driver. Code: sectors 0-4, 128 KiB. */
MEMORY
{
  FLASH  : ORIGIN = 0x08000000, LENGTH = 128K
  RELEASE : ORIGIN = 0x08020000, LENGTH = 128K
  SLOT_A : ORIGIN = 0x08040000, LENGTH = 128K
  SLOT_B : ORIGIN = 0x08060000, LENGTH = 128K
  RAM    : ORIGIN = 0x20000000, LENGTH = 96K
}

_slot_a_start = ORIGIN(SLOT_A);
_slot_b_start = ORIGIN(SLOT_B);
_slot_len = LENGTH(SLOT_A);
_release_start = ORIGIN(RELEASE);
_release_len = LENGTH(RELEASE);
