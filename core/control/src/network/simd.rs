//! Which vector instructions the network's passes use: detected at run time (x86-64) or fixed
//! by the target (aarch64: NEON and FMA are part of its baseline), and overridable with the
//! environment variable [`SIMD_ENV`] so that a narrower path can be measured, or forced, on a
//! wider CPU (for example the AVX2 path on an AVX-512 machine).
//!
//! Shared by inference ([`super::Mlp`]) and the trainer (`handeye-train`), which both choose
//! their passes with [`Simd::selected`].

use std::sync::OnceLock;

/// The environment variable that overrides the detected path: `auto` (or unset: the best path
/// this CPU runs), `avx512`, `avx2`, `portable` or `neon`. A path the CPU cannot run, or an
/// unknown value, is an error ([`SimdError`]), never silently replaced.
pub const SIMD_ENV: &str = "HANDEYE_SIMD";

/// A code path of the network's passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Simd {
    /// Plain Rust compiled for the target's baseline (SSE2 on x86-64, NEON on aarch64), separate
    /// multiply and add (Rust never fuses them), so results do not depend on the CPU.
    Portable,
    /// x86-64 with AVX2 and FMA (Intel Haswell and later, AMD Zen): four lanes, fused
    /// multiply-add.
    Avx2Fma,
    /// x86-64 with AVX-512F (and AVX2, FMA): eight lanes, fused multiply-add.
    Avx512,
    /// aarch64 with NEON and FMA (its baseline): two lanes, fused multiply-add.
    Neon,
}

/// An unusable [`SIMD_ENV`] value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimdError {
    /// Not one of the known names.
    #[error("{SIMD_ENV}={value:?}: unknown path (expected auto, avx512, avx2, portable or neon)")]
    Unknown {
        /// The value found.
        value: String,
    },
    /// A path this CPU (or target) cannot run.
    #[error("{SIMD_ENV}={value:?}: this CPU cannot run the {path} path (it lacks {missing})")]
    Unsupported {
        /// The value found.
        value: String,
        /// The path asked for.
        path: &'static str,
        /// What the CPU or target lacks.
        missing: &'static str,
    },
}

impl Simd {
    /// Every path, widest first.
    pub const ALL: [Simd; 4] = [Simd::Avx512, Simd::Avx2Fma, Simd::Neon, Simd::Portable];

    /// The name used by [`SIMD_ENV`], benchmarks and reports.
    pub fn name(self) -> &'static str {
        match self {
            Simd::Portable => "portable",
            Simd::Avx2Fma => "avx2",
            Simd::Avx512 => "avx512",
            Simd::Neon => "neon",
        }
    }

    /// Parses a [`SIMD_ENV`] name (`auto` is not a path: see [`Simd::from_setting`]).
    pub fn from_name(name: &str) -> Option<Simd> {
        Simd::ALL.into_iter().find(|s| s.name() == name)
    }

    /// What this CPU lacks to run the path, or `None` if it runs it.
    pub fn missing(self) -> Option<&'static str> {
        match self {
            Simd::Portable => None,
            Simd::Avx2Fma => {
                #[cfg(target_arch = "x86_64")]
                {
                    if std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma")
                    {
                        return None;
                    }
                    Some("avx2 and fma")
                }
                #[cfg(not(target_arch = "x86_64"))]
                Some("x86-64")
            }
            Simd::Avx512 => {
                #[cfg(target_arch = "x86_64")]
                {
                    if std::arch::is_x86_feature_detected!("avx512f")
                        && std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma")
                    {
                        return None;
                    }
                    Some("avx512f")
                }
                #[cfg(not(target_arch = "x86_64"))]
                Some("x86-64")
            }
            Simd::Neon => {
                #[cfg(target_arch = "aarch64")]
                {
                    None
                }
                #[cfg(not(target_arch = "aarch64"))]
                Some("aarch64")
            }
        }
    }

    /// Whether this CPU runs the path.
    pub fn supported(self) -> bool {
        self.missing().is_none()
    }

    /// The paths this CPU runs, widest first (always ends with [`Simd::Portable`]).
    pub fn all_supported() -> impl Iterator<Item = Simd> {
        Simd::ALL.into_iter().filter(|s| s.supported())
    }

    /// The widest path this CPU runs.
    pub fn best() -> Simd {
        Simd::all_supported().next().unwrap_or(Simd::Portable)
    }

    /// The path for a [`SIMD_ENV`] value: `None`, empty or `auto` is [`Simd::best`].
    pub fn from_setting(value: Option<&str>) -> Result<Simd, SimdError> {
        let value = match value.map(str::trim) {
            None | Some("") | Some("auto") => return Ok(Simd::best()),
            Some(v) => v,
        };
        let path = Simd::from_name(value).ok_or_else(|| SimdError::Unknown {
            value: value.into(),
        })?;
        match path.missing() {
            None => Ok(path),
            Some(missing) => Err(SimdError::Unsupported {
                value: value.into(),
                path: path.name(),
                missing,
            }),
        }
    }

    /// The path of this process: [`SIMD_ENV`] if set, else [`Simd::best`]. Read once; later
    /// calls return the cached answer without touching the environment.
    pub fn selected() -> Result<Simd, SimdError> {
        static SELECTED: OnceLock<Result<Simd, SimdError>> = OnceLock::new();
        SELECTED
            .get_or_init(|| {
                let value = std::env::var(SIMD_ENV).ok();
                Simd::from_setting(value.as_deref())
            })
            .clone()
    }
}

impl std::fmt::Display for Simd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
