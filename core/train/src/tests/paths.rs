//! The code paths with fused multiply-adds (avx512, avx2, neon) give bit-identical passes and
//! trained networks: they keep the same eight logical lanes, the same order of operations and
//! the same reduction tree (`batch::LANES`). Paths this CPU lacks are skipped and named.

use super::*;

/// The FMA paths, widest first.
const FMA_PATHS: [Simd; 3] = [Simd::Avx512, Simd::Avx2Fma, Simd::Neon];

/// The FMA paths this CPU runs; prints which ran and which were skipped.
fn fma_paths(test: &str) -> Vec<Simd> {
    let (run, skip): (Vec<Simd>, Vec<Simd>) = FMA_PATHS.into_iter().partition(|s| s.supported());
    let names = |v: &[Simd]| v.iter().map(|s| s.name()).collect::<Vec<_>>().join(", ");
    eprintln!(
        "{test}: ran {}; skipped (CPU lacks): {}",
        names(&run),
        names(&skip)
    );
    run
}

#[test]
fn fma_paths_give_bit_identical_passes() {
    // 203 samples in 3 shards: full blocks of 8 and a padded one in each.
    let (h, n) = (40, 203);
    let samples = random_samples(n, 5, wiggly);
    let refs: Vec<&Sample> = samples.iter().collect();
    let norm = Normalisation::of(&refs);
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let theta: Vec<f64> = (0..parameter_count(h))
        .map(|_| 2.0 * uniform_pm1(&mut rng))
        .collect();
    let paths = fma_paths("passes");
    let mut first: Option<(Simd, u64, Vec<u64>)> = None;
    for simd in paths {
        let mut batch = Sharded::new(&refs, &norm, h, 3, 1, simd);
        let mut g = vec![0.0; theta.len()];
        let f = batch.value_grad(&theta, &mut g).to_bits();
        let g: Vec<u64> = g.iter().map(|v| v.to_bits()).collect();
        match &first {
            None => first = Some((simd, f, g)),
            Some((s0, f0, g0)) => {
                assert_eq!(f, *f0, "loss: {simd} vs {s0}");
                for (i, (a, b)) in g.iter().zip(g0).enumerate() {
                    assert_eq!(a, b, "gradient entry {i}: {simd} vs {s0}");
                }
            }
        }
    }
}

/// [`fingerprint`] of the weights and the validation MSE's bits of the network trained by
/// `fma_paths_train_bit_identical_networks`.
const RECORDED: (u64, u64) = (0xf7a5_aee8_922b_6725, 0x3fb8_35bd_b75f_17da);

/// FNV-1a over the bits.
fn fingerprint(bits: &[u64]) -> u64 {
    bits.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        b.to_le_bytes()
            .iter()
            .fold(h, |h, &x| (h ^ x as u64).wrapping_mul(0x100_0000_01b3))
    })
}

/// The bits of every weight and bias of `mlp`.
fn weight_bits(mlp: &Mlp) -> Vec<u64> {
    let parts = [
        mlp.w1.as_slice(),
        mlp.b1.as_slice(),
        mlp.w2.as_slice(),
        mlp.b2.as_slice(),
    ];
    parts
        .iter()
        .flat_map(|p| p.iter().map(|v| v.to_bits()))
        .collect()
}

#[test]
fn fma_paths_train_bit_identical_networks() {
    // Long enough for L-BFGS to amplify any rounding difference into visibly different weights
    // (the 4-lane AVX2 passes of before failed this test).
    let samples = random_samples(400, 13, wiggly);
    let opts = TrainOptions {
        hidden: 9,
        iterations: 300,
        seed: 3,
        validation_fraction: 0.15,
        weight_decay: 0.0,
        threads: 1,
    };
    let mut first: Option<(Simd, Vec<u64>, TrainReport)> = None;
    for simd in fma_paths("training") {
        let (mlp, rep) = train_on(&samples, &opts, simd, &mut no_progress()).unwrap();
        assert_eq!(rep.simd, simd);
        let doc = weight_bits(&mlp);
        // The same network on every machine, of either architecture (a CPU with one FMA path
        // has nothing to compare with in-process): the fingerprint recorded on the avx512 and
        // avx2 paths of x86-64. A deliberate change of the trainer's arithmetic changes it;
        // then record the new value printed here.
        let print = (fingerprint(&doc), rep.validation_mse.to_bits());
        assert_eq!(print, RECORDED, "{simd}: fingerprint {print:#x?}");
        match &first {
            None => first = Some((simd, doc, rep)),
            Some((s0, doc0, rep0)) => {
                // Every weight and bias, bit for bit, and the report.
                assert!(doc == *doc0, "weights differ: {simd} vs {s0}");
                assert_eq!(rep.train_mse.to_bits(), rep0.train_mse.to_bits());
                assert_eq!(rep.validation_mse.to_bits(), rep0.validation_mse.to_bits());
                assert_eq!(
                    (rep.iterations_run, rep.evaluations),
                    (rep0.iterations_run, rep0.evaluations)
                );
            }
        }
    }
}

#[test]
fn train_on_refuses_a_path_the_cpu_lacks() {
    let samples = random_samples(50, 1, smooth);
    for simd in Simd::ALL.into_iter().filter(|s| !s.supported()) {
        let e = train_on(&samples, &TrainOptions::default(), simd, &mut no_progress());
        assert!(
            matches!(e, Err(TrainError::Simd(SimdError::Unsupported { .. }))),
            "{simd}"
        );
    }
}
