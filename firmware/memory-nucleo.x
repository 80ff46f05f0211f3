/* STM32F401RE (NUCLEO-F401RE): 512 KiB flash, 96 KiB SRAM. The last flash
   sector (7, 128 KiB) is the weights' slot. */
MEMORY
{
  FLASH   : ORIGIN = 0x08000000, LENGTH = 384K
  WEIGHTS : ORIGIN = 0x08060000, LENGTH = 128K
  RAM     : ORIGIN = 0x20000000, LENGTH = 96K
}

_weights_start = ORIGIN(WEIGHTS);
_weights_len = LENGTH(WEIGHTS);
