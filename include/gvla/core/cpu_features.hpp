// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Run-time CPU feature queries for the kernels that compile several versions of a
/// loop (baseline, AVX2, AVX-512) and pick the widest the running CPU has.
///
/// `GVLA_DETAIL_X86_DISPATCH` is 1 on x86-64 with GCC or Clang (the multi-version kernels
/// exist), 0 elsewhere (only the baseline loops exist). The queries below are declared on
/// x86 (32 or 64 bit) with GCC or Clang, where `<immintrin.h>` is included. `GVLA_DETAIL_AVX512` is 1 when the AVX-512
/// versions are compiled too (x86-64 with GCC or Clang). Their results equal the baseline's
/// bit for bit: with GCC they carry `optimize("fp-contract=off")`
/// (`GVLA_DETAIL_NO_FP_CONTRACT`), since AVX-512 targets bring FMA; Clang does not contract
/// separate intrinsics, and every product that an addition follows passes through an empty
/// `asm` (`no_contract`), which neither compiler can fuse across.
///
/// The queries read the CPU's feature bits (`__builtin_cpu_supports`): cheap, pure and
/// thread-safe. They are internal (`gvla::detail`); kernels of any area may use them.

#if (defined(__GNUC__) || defined(__clang__)) && (defined(__x86_64__) || defined(__i386__))
#define GVLA_DETAIL_X86_QUERIES 1
#include <cpuid.h>
#include <immintrin.h>
#else
#define GVLA_DETAIL_X86_QUERIES 0
#endif
#if GVLA_DETAIL_X86_QUERIES && defined(__x86_64__)
#define GVLA_DETAIL_X86_DISPATCH 1
#else
#define GVLA_DETAIL_X86_DISPATCH 0
#endif
#if GVLA_DETAIL_X86_DISPATCH
#define GVLA_DETAIL_AVX512 1
#else
#define GVLA_DETAIL_AVX512 0
#endif
/// `GVLA_DETAIL_NO_FP_CONTRACT`: the last attribute of a kernel that must round like the
/// portable code (`[[gnu::target(...), GVLA_DETAIL_NO_FP_CONTRACT]]`; empty with Clang).
/// `GVLA_DETAIL_FP_CONTRACT_OFF`: the first line of the body of scalar code such a kernel
/// inlines (Clang's `fp contract(off)` pragma: in a function whose target has FMA, Clang
/// contracts `a * b + c` written in one expression; empty with GCC, where the kernel's
/// attribute covers what it inlines).
#if defined(__clang__)
#define GVLA_DETAIL_NO_FP_CONTRACT
#define GVLA_DETAIL_FP_CONTRACT_OFF _Pragma("clang fp contract(off)")
#else
#define GVLA_DETAIL_NO_FP_CONTRACT gnu::optimize("fp-contract=off")
#define GVLA_DETAIL_FP_CONTRACT_OFF
#endif

/// `GVLA_DETAIL_AVX2_KERNEL`: the attributes of an AVX2 kernel that must round like the
/// portable code: the AVX2 target and, with GCC, no contraction into fused multiply-adds (a
/// base target with FMA would allow it; Clang does not contract separate intrinsics).
#if defined(__clang__)
#define GVLA_DETAIL_AVX2_KERNEL gnu::target("avx2")
#else
#define GVLA_DETAIL_AVX2_KERNEL gnu::target("avx2"), gnu::optimize("fp-contract=off")
#endif

namespace gvla::detail {

#if GVLA_DETAIL_X86_QUERIES
/// @brief True when the running CPU has AVX2 (read-only CPU feature query).
[[nodiscard]] inline bool cpu_has_avx2() noexcept { return __builtin_cpu_supports("avx2"); }

/// @brief True when the running CPU has AVX2, BMI2 and POPCNT (what the crop kernels need).
[[nodiscard]] inline bool cpu_has_avx2_bmi2() noexcept {
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi2") && __builtin_cpu_supports("popcnt");
}

/// @brief True on AMD family 17h (Zen 1 / 2), whose BMI2 `pext` is microcoded and slow.
[[nodiscard]] inline bool cpu_is_amd_family_17h() noexcept { return __builtin_cpu_is("amdfam17h"); }
#endif

#if GVLA_DETAIL_AVX512
/// @brief True on CPUs where AVX-512's memory-form compress store (`vpcompressd m, k, zmm`)
/// was measured faster than a register compress and a full store at a running position:
/// AMD family 1Ah (Zen 5) and later. Zen 4 (family 19h) runs the memory form as a long
/// microcoded sequence, and it is not used on other CPUs either (not measured). Reads CPUID
/// leaf 0 and 1 once.
[[nodiscard]] inline bool cpu_prefers_compress_store() noexcept {
  static const bool yes = [] {
    unsigned a = 0, b = 0, c = 0, d = 0;
    if (!__get_cpuid(0, &a, &b, &c, &d)) return false;
    const bool amd = b == 0x68747541u && d == 0x69746e65u && c == 0x444d4163u;  // "AuthenticAMD"
    if (!amd || !__get_cpuid(1, &a, &b, &c, &d)) return false;
    const unsigned base = (a >> 8) & 0xFu, family = base == 0xFu ? base + ((a >> 20) & 0xFFu) : base;
    return family >= 0x1Au;
  }();
  return yes;
}

/// @brief True when the running CPU has AVX-512 F, BW, DQ and VL (read-only CPU feature query).
[[nodiscard]] inline bool cpu_has_avx512() noexcept {
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
         __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
}
#endif

}  // namespace gvla::detail
