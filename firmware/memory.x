/* STM32F405RG as QEMU's netduinoplus2 models it: 1 MiB flash, 128 KiB SRAM
   (SRAM1 112 KiB + SRAM2 16 KiB, contiguous). The 64 KiB CCM is not used. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
