/* STM32F405RG as QEMU's netduinoplus2 models it: 1 MiB flash, 128 KiB SRAM
   (SRAM1 112 KiB + SRAM2 16 KiB, contiguous). The 64 KiB CCM is not used.
   The last flash sector (11, 128 KiB) is the weights' slot: a u32 length
   and a weight file (docs/weight-format.md). */
MEMORY
{
  FLASH   : ORIGIN = 0x08000000, LENGTH = 896K
  WEIGHTS : ORIGIN = 0x080E0000, LENGTH = 128K
  RAM     : ORIGIN = 0x20000000, LENGTH = 128K
}

_weights_start = ORIGIN(WEIGHTS);
_weights_len = LENGTH(WEIGHTS);
