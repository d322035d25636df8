//! AVX2 instructions that rustc 1.95 does not emit for their intrinsics in the loops of this
//! crate, as one instruction each through `asm!`. The intrinsics are written as generic
//! operations that LLVM rewrites: `_mm256_hadd_epi16` became seven shuffles, blends and adds,
//! `_mm256_hadd_epi32` two `vshufps` and an add, and `_mm256_mulhi_epu16` / `_mm256_avg_epu16`,
//! on values computed or loaded just before, stayed widened to 32 bits (zero-extensions,
//! multiplies or adds and shifts, a pack and a permute per vector).

use std::arch::x86_64::__m256i;

/// Defines `fn $name(a, b) -> __m256i` as the one AVX2 instruction `$insn` on two registers.
macro_rules! ymm_binary {
    ($($(#[$doc:meta])* $name:ident = $insn:literal;)*) => {$(
        $(#[$doc])*
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(crate) fn $name(a: __m256i, b: __m256i) -> __m256i {
            let r: __m256i;
            // SAFETY: one AVX2 instruction (enabled here) on registers only: no memory, no
            // stack, no flags.
            unsafe {
                std::arch::asm!(
                    concat!($insn, " {r}, {a}, {b}"),
                    r = lateout(ymm_reg) r,
                    a = in(ymm_reg) a,
                    b = in(ymm_reg) b,
                    options(pure, nomem, nostack, preserves_flags),
                );
            }
            r
        }
    )*};
}

ymm_binary! {
    /// `_mm256_hadd_epi16`: `vphaddw`.
    hadd_epi16 = "vphaddw";
    /// `_mm256_hadd_epi32`: `vphaddd`.
    hadd_epi32 = "vphaddd";
    /// `_mm256_mulhi_epu16`: `vpmulhuw`.
    mulhi_epu16 = "vpmulhuw";
    /// `_mm256_avg_epu16`: `vpavgw`.
    avg_epu16 = "vpavgw";
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::arch::x86_64::*;

    /// Each instruction gives its intrinsic's lanes, on bytes biased to 0, 127, 128 and 255
    /// (the words' and dwords' extremes).
    #[test]
    fn each_instruction_is_its_intrinsic() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        for seed in 0..500 {
            let v = super::super::tests::bytes(64, seed, &[0, 0x7f, 0x80, 0xff]);
            // SAFETY: AVX2 checked above; the loads read 64 bytes of `v`.
            unsafe {
                let a = _mm256_loadu_si256(v.as_ptr().cast());
                let b = _mm256_loadu_si256(v.as_ptr().add(32).cast());
                let same =
                    |x: __m256i, y: __m256i| _mm256_movemask_epi8(_mm256_cmpeq_epi8(x, y)) == -1;
                assert!(same(hadd_epi16(a, b), _mm256_hadd_epi16(a, b)), "{seed}");
                assert!(same(hadd_epi32(a, b), _mm256_hadd_epi32(a, b)), "{seed}");
                assert!(same(mulhi_epu16(a, b), _mm256_mulhi_epu16(a, b)), "{seed}");
                assert!(same(avg_epu16(a, b), _mm256_avg_epu16(a, b)), "{seed}");
            }
        }
    }
}
