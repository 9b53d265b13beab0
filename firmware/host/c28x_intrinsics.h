/* c28x_intrinsics.h: a host model of the TI C28x compiler intrinsics that pecgen_iq.h uses
 * under __TMS320C28XX__, so that branch is built and tested with gcc (tests/test_timing.py):
 *   gcc -D__TMS320C28XX__ -include firmware/host/c28x_intrinsics.h ...
 * Semantics as TI documents them (TMS320C28x Optimizing C/C++ Compiler User's Guide,
 * SPRU514, intrinsics table; C2000Ware IQmathLib.h):
 *   __IQmpy(a, b, N)  (int32)((int64)a * b >> N), N a constant in 1..31 (IMPYL/QMPYL + LSL64)
 *   __qmpy32(a, b, q) (int32)((int64)a * b >> q), q a constant; q = 32 is QMPYL's high word
 *   __IQsat(x, max, min) x clamped to [min, max] (MINL/MAXL)
 * A shift count outside its range does not compile (negative array size), as it would be
 * refused by the TI compiler rather than silently computed. Never part of the firmware.
 */
#ifndef PEC_C28X_INTRINSICS_H
#define PEC_C28X_INTRINSICS_H

#include <stdint.h>

static inline int32_t pec_fake_wrap32(int64_t x)
{
    const uint32_t w = (uint32_t)((uint64_t)x & 0xFFFFFFFFu);
    return (w <= (uint32_t)INT32_MAX) ? (int32_t)w : (int32_t)(w - 2147483648u) - INT32_MAX - 1;
}

static inline int32_t pec_fake_qmpy(int32_t a, int32_t b, int16_t q)
{
    return pec_fake_wrap32(((int64_t)a * (int64_t)b) >> q);
}

static inline int32_t pec_fake_iqsat(int32_t x, int32_t max, int32_t min)
{
    return (x > max) ? max : ((x < min) ? min : x);
}

#define PEC_FAKE_RANGE(n, lo, hi) ((void)sizeof(char[((n) >= (lo) && (n) <= (hi)) ? 1 : -1]))
#define __IQmpy(a, b, n) (PEC_FAKE_RANGE(n, 1, 31), pec_fake_qmpy((a), (b), (int16_t)(n)))
#define __qmpy32(a, b, q) (PEC_FAKE_RANGE(q, 0, 63), pec_fake_qmpy((a), (b), (int16_t)(q)))
#define __IQsat(x, max, min) pec_fake_iqsat((x), (max), (min))

#endif /* PEC_C28X_INTRINSICS_H */
