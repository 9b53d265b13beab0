"""Verification of what was generated: the host gcc build loaded with ctypes, the bit-exact comparison with the emulator and the float reference, the on-target self-test vectors, and the fuzzers."""
