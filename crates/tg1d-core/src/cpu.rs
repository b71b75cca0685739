//! CPU feature levels: which instructions the hot passes use, chosen once at run time
//! (docs/performance.md, "CPU feature levels").
//!
//! The passes that carry the arithmetic of a step (the forward kernel pass, the assembly, the
//! mass solve, the adjoint's element and node passes) are compiled once per level: their
//! bodies are generic over a [`Level`] marker and `#[inline(always)]`, and [`dispatch!`]
//! writes the entry of each pass, which calls the copy of the level that runs. The x86-64-v3
//! copy sits in a function with `#[target_feature(enable = "avx2,fma")]`, so that its inlined
//! body uses AVX2 and fused multiply-adds; the baseline copy uses what every processor of the
//! target has (SSE2 on x86-64) and no fused multiply-add (a software `fma` call would be tens
//! of times slower than a multiply and an add).
//!
//! Results are deterministic for a level: the same bits on every run and every machine that
//! runs that level. The two levels differ in the last bits (one rounding of a fused
//! multiply-add against two). On aarch64 the baseline has NEON and FMA, and fuses.
//!
//! The level is the best the processor has, unless the environment variable `TG1D_CPU` (read
//! once, at the first pass) asks for another: `baseline`, `x86-64-v3` or `auto`. It can only
//! lower the level: asking for `x86-64-v3` on a processor without AVX2 and FMA runs the
//! baseline (its instructions would fault).

use crate::error::{Result, Tg1dError};
use std::sync::atomic::{AtomicU8, Ordering};

/// A feature level's compile-time facts, a marker type per level.
pub(crate) trait Level: Copy + 'static {
    /// whether [`crate::simd::MulAdd::mul_add`] is one fused multiply-add (one rounding)
    const FMA: bool;
}

/// What every processor of the target has: SSE2 on x86-64 (no FMA, the multiply-adds are a
/// multiply and an add); NEON and FMA on aarch64 (fused).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Baseline;

impl Level for Baseline {
    const FMA: bool = cfg!(target_arch = "aarch64");
}

/// x86-64-v3: AVX2 and FMA (Haswell, 2013, and later; AMD since Excavator / Zen). (Used by
/// the passes on x86-64 only; elsewhere by the tests, which run its arithmetic anywhere.)
#[derive(Clone, Copy, Debug)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct X86V3;

impl Level for X86V3 {
    const FMA: bool = true;
}

/// The feature level the hot passes run at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum CpuLevel {
    /// every processor of the target (x86-64: SSE2, no FMA; aarch64: NEON and FMA)
    Baseline,
    /// x86-64 with AVX2 and FMA
    X86V3,
}

impl CpuLevel {
    /// `"baseline"` or `"x86-64-v3"`, the values `TG1D_CPU` takes.
    pub fn name(self) -> &'static str {
        match self {
            CpuLevel::Baseline => "baseline",
            CpuLevel::X86V3 => "x86-64-v3",
        }
    }
}

impl std::fmt::Display for CpuLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The name of the environment variable that forces a level.
pub const ENV_VAR: &str = "TG1D_CPU";

/// The best level this processor runs.
pub fn detected() -> CpuLevel {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return CpuLevel::X86V3;
        }
    }
    CpuLevel::Baseline
}

/// The level a value of `TG1D_CPU` asks for: `None` for `auto` or an empty value (the
/// detected level), an `Input` error naming the variable for anything else.
pub fn parse_request(value: &str) -> Result<Option<CpuLevel>> {
    match value.trim().to_ascii_lowercase().as_str() {
        "" | "auto" => Ok(None),
        "baseline" => Ok(Some(CpuLevel::Baseline)),
        "x86-64-v3" => Ok(Some(CpuLevel::X86V3)),
        other => Err(Tg1dError::input(
            ENV_VAR,
            format!(
                "`{other}` is not a CPU level -- use baseline, x86-64-v3 or auto (or unset it)"
            ),
        )),
    }
}

/// The level that runs for a request: the request, if this processor has it; else the
/// detected level.
fn resolve(request: Option<CpuLevel>, detected: CpuLevel) -> CpuLevel {
    match (request, detected) {
        (Some(CpuLevel::Baseline), _) => CpuLevel::Baseline,
        _ => detected,
    }
}

/// The request in the environment: `TG1D_CPU`'s value parsed (unset: `None`); an error for a
/// value that names no level or is not Unicode.
pub fn requested() -> Result<Option<CpuLevel>> {
    match std::env::var(ENV_VAR) {
        Ok(v) => parse_request(&v),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => Err(Tg1dError::input(
            ENV_VAR,
            "the value is not Unicode -- use baseline, x86-64-v3 or auto",
        )),
    }
}

const UNSET: u8 = 0;
const BASELINE: u8 = 1;
const V3: u8 = 2;

/// The level of this process, decided at the first call.
static LEVEL: AtomicU8 = AtomicU8::new(UNSET);

/// The level the hot passes of this process run at: the detected one, or the one `TG1D_CPU`
/// asks for (read at the first call; a value that names no level is ignored here, and
/// reported by [`requested`]).
#[inline]
pub fn level() -> CpuLevel {
    match LEVEL.load(Ordering::Relaxed) {
        BASELINE => CpuLevel::Baseline,
        V3 => CpuLevel::X86V3,
        _ => init(),
    }
}

#[cold]
fn init() -> CpuLevel {
    let l = resolve(requested().unwrap_or(None), detected());
    // (two threads racing here store the same value)
    LEVEL.store(
        match l {
            CpuLevel::Baseline => BASELINE,
            CpuLevel::X86V3 => V3,
        },
        Ordering::Relaxed,
    );
    l
}

/// Whether the x86-64-v3 copies run: true only when the processor has AVX2 and FMA (what
/// makes calling them sound).
#[inline(always)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) fn runs_x86_v3() -> bool {
    level() == CpuLevel::X86V3
}

/// `fn name(args) -> R => body_path` (or `=> body_path[C, ...]`): the entry of a hot pass,
/// which runs `body_path::<L>(args)` (`body_path::<L, C, ...>(args)`, const arguments after
/// the level) at the level of the process ([`level`]), `body_path` being an
/// `#[inline(always)]` function generic over `L: Level` (see the module documentation). Each
/// level's copy is a function of its own, never inlined into the caller.
macro_rules! dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?
        => $($body:ident)::+ $([$($g:expr),*])?) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            #[allow(clippy::too_many_arguments)]
            unsafe fn v3($($arg: $ty),*) $(-> $ret)? {
                $($body)::+::<$crate::cpu::X86V3 $($(, { $g })*)?>($($arg),*)
            }
            #[inline(never)]
            #[allow(clippy::too_many_arguments)]
            fn base($($arg: $ty),*) $(-> $ret)? {
                $($body)::+::<$crate::cpu::Baseline $($(, { $g })*)?>($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            if $crate::cpu::runs_x86_v3() {
                // SAFETY: the x86-64-v3 level runs only on a processor with AVX2 and FMA
                // (`cpu::runs_x86_v3`)
                return unsafe { v3($($arg),*) };
            }
            base($($arg),*)
        }
    };
}
pub(crate) use dispatch;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_and_only_lower_the_level() {
        assert_eq!(parse_request("").unwrap(), None);
        assert_eq!(parse_request(" Auto ").unwrap(), None);
        assert_eq!(parse_request("baseline").unwrap(), Some(CpuLevel::Baseline));
        assert_eq!(parse_request("X86-64-V3").unwrap(), Some(CpuLevel::X86V3));
        let e = parse_request("avx512").unwrap_err();
        assert!(e.to_string().contains("TG1D_CPU") && e.to_string().contains("avx512"));
        for d in [CpuLevel::Baseline, CpuLevel::X86V3] {
            assert_eq!(resolve(None, d), d);
            assert_eq!(resolve(Some(CpuLevel::Baseline), d), CpuLevel::Baseline);
        }
        // asking for more than the processor has runs what it has
        assert_eq!(
            resolve(Some(CpuLevel::X86V3), CpuLevel::Baseline),
            CpuLevel::Baseline
        );
        assert_eq!(CpuLevel::X86V3.to_string(), "x86-64-v3");
        assert_eq!(
            parse_request(CpuLevel::Baseline.name()).unwrap(),
            Some(CpuLevel::Baseline)
        );
    }

    #[test]
    fn the_level_of_the_process_is_one_the_processor_runs() {
        let l = level();
        assert_eq!(l, level());
        if detected() == CpuLevel::Baseline {
            assert_eq!(l, CpuLevel::Baseline);
        }
        if let Ok(Some(CpuLevel::Baseline)) = requested() {
            assert_eq!(l, CpuLevel::Baseline);
        }
    }
}
