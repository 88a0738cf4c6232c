/* QEMU's mps2-an500 (Cortex-M7): code in 4 MB at 0, data in 4 MB at 0x2000_0000. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
