//! Run-time SIMD dispatch: the [`Isa`] levels the kernels are compiled for, the
//! `Avx512` detection token that the intrinsics kernels require, and the
//! `multiversion!` macro that compiles one body per level and calls the widest the CPU
//! has.

/// A SIMD level the kernels are compiled for; ordered from narrowest to widest.
///
/// Only the number of lanes differs between levels (every level computes the same fused
/// multiply-adds: in hardware on AVX2 and AVX-512, which require FMA here, in software on
/// AVX and the baseline), so every level gives bit-identical results; the widest one the
/// CPU has is merely the fastest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    /// The target's baseline (SSE2 on x86-64).
    Base,
    /// x86-64 AVX (256-bit float lanes).
    Avx,
    /// x86-64 AVX2 with FMA (256-bit integer lanes too).
    Avx2,
    /// x86-64 AVX-512F with FMA (512-bit lanes).
    Avx512,
}

impl Isa {
    /// The widest level this CPU supports (in unit tests, at most the level set by
    /// `with_isa_cap`).
    pub fn detect() -> Self {
        let top = Self::cpu();
        #[cfg(test)]
        let top = top.min(ISA_CAP.with(std::cell::Cell::get));
        top
    }

    /// The widest level this CPU supports.
    fn cpu() -> Self {
        if Avx512::detect().is_some() {
            return Isa::Avx512;
        }
        #[cfg(target_arch = "x86_64")]
        {
            let fma = std::arch::is_x86_feature_detected!("fma");
            if fma && std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
            if std::arch::is_x86_feature_detected!("avx") {
                return Isa::Avx;
            }
        }
        Isa::Base
    }

    /// Every level this CPU supports, narrowest first.
    pub fn available() -> Vec<Self> {
        let top = Self::cpu();
        [Isa::Base, Isa::Avx, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|&l| l <= top)
            .collect()
    }
}

/// Proof that the CPU has AVX-512F and FMA: the only way to get one is a successful
/// run-time detection, [`Avx512::detect`]. The kernels written with AVX-512 intrinsics
/// take one, so safe code cannot reach them on a CPU without these instructions.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx512 {
    _detected: (),
}

impl Avx512 {
    /// A token if the CPU has AVX-512F and FMA (never off x86-64).
    #[inline(always)]
    pub(crate) fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Some(Avx512 { _detected: () });
        }
        None
    }
}

/// Proof that the CPU has AVX2 and FMA: the only way to get one is a successful run-time
/// detection, [`Avx2::detect`]. The kernels written with AVX2 intrinsics take one, so
/// safe code cannot reach them on a CPU without these instructions.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2 {
    _detected: (),
}

impl Avx2 {
    /// A token if the CPU has AVX2 and FMA (never off x86-64).
    #[inline(always)]
    pub(crate) fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Some(Avx2 { _detected: () });
        }
        None
    }
}

#[cfg(test)]
thread_local! {
    /// The widest level [`Isa::detect`] reports on this thread (unit tests only).
    static ISA_CAP: std::cell::Cell<Isa> = const { std::cell::Cell::new(Isa::Avx512) };
}

/// Runs `f` with [`Isa::detect`] reporting at most `isa` on this thread (unit tests only:
/// to run whole computations on every SIMD level and compare the bits).
#[cfg(test)]
pub(crate) fn with_isa_cap<R>(isa: Isa, f: impl FnOnce() -> R) -> R {
    let old = ISA_CAP.with(|c| c.replace(isa));
    let r = f();
    ISA_CAP.with(|c| c.set(old));
    r
}

/// Defines `fn $name(isa: Isa, args..)` that runs `$body` compiled for the widest SIMD
/// level that is both at most `isa` and supported by the CPU (checked at the call).
///
/// `$body` (usually a call of an `#[inline(always)]` generic function) is compiled once
/// per level inside a `#[target_feature]` function, so LLVM vectorises the same source
/// with 512-, 256- or 128-bit lanes. Per-level bodies may differ (`avx512(cpu) => ..,
/// avx2 => .., avx => .., base => ..`), e.g. to pick a register tile that fits the
/// level's register file; they must compute the same thing. The AVX-512 body binds the
/// pattern in parentheses to the [`Avx512`] token of the detection that selected it, for
/// the intrinsics kernels.
macro_rules! multiversion {
    (
        $(#[$attr:meta])*
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? { all => $body:expr $(,)? }
    ) => {
        $crate::kernels::dispatch::multiversion! {
            $(#[$attr])*
            $vis fn $name($($arg: $ty),*) $(-> $ret)? {
                avx512(_) => $body,
                avx2 => $body,
                avx => $body,
                base => $body,
            }
        }
    };
    (
        $(#[$attr:meta])*
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? {
            avx512($cpu:pat_param) => $avx512:expr,
            avx2 => $avx2:expr,
            avx => $avx:expr,
            base => $base:expr $(,)?
        }
    ) => {
        $(#[$attr])*
        // Unsafe only to call the `#[target_feature]` variants, each after run-time
        // detection of its features.
        #[allow(unsafe_code, clippy::too_many_arguments)]
        $vis fn $name(isa: $crate::kernels::dispatch::Isa, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx512(
                    $cpu: $crate::kernels::dispatch::Avx512,
                    $($arg: $ty),*
                ) $(-> $ret)? { $avx512 }
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx2($($arg: $ty),*) $(-> $ret)? { $avx2 }
                #[target_feature(enable = "avx")]
                #[allow(clippy::too_many_arguments)]
                fn avx($($arg: $ty),*) $(-> $ret)? { $avx }
                if isa >= $crate::kernels::dispatch::Isa::Avx512
                    && let Some(cpu) = $crate::kernels::dispatch::Avx512::detect()
                {
                    // SAFETY: `cpu` exists, so the CPU supports AVX-512F and FMA (run-time
                    // detection), which is all that calling a `target_feature(enable =
                    // "avx512f,fma")` function requires; the function itself is safe code.
                    return unsafe { avx512(cpu, $($arg),*) };
                }
                if isa >= $crate::kernels::dispatch::Isa::Avx2
                    && std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the CPU supports AVX2 and FMA (checked just above); see above.
                    return unsafe { avx2($($arg),*) };
                }
                if isa >= $crate::kernels::dispatch::Isa::Avx && std::arch::is_x86_feature_detected!("avx") {
                    // SAFETY: the CPU supports AVX (checked just above); see above.
                    return unsafe { avx($($arg),*) };
                }
            }
            let _ = isa;
            $base
        }
    };
}
pub(crate) use multiversion;
