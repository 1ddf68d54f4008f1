/* QEMU mps2-an386 (AN386, Cortex-M4F), from QEMU's hw/arm/mps2.c:
 *   0x00000000 .. 0x003fffff  ZBT SSRAM1 (4 MiB), used as code "flash";
 *                              the vector table is read from address 0
 *   0x20000000 .. 0x203fffff  ZBT SSRAM2&3 (4 MiB), data and stack */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
