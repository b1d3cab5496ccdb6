//! The network's inference on every code path this CPU runs, against tract (0.21, f64 and f32)
//! on the same 9-40-3 network (the shipped `config/weights/default.json`, with its input and
//! output normalisation), in one criterion run.
//!
//!   cargo bench --manifest-path bench/inference/Cargo.toml -- inference
//!
//! Benchmarks: `inference/9-40-3/<path>` for each [`Simd`] path the CPU runs (`avx512`,
//! `avx2`, `portable` on an AVX-512 x86-64), `inference/9-40-3/auto` (the path a daemon would
//! choose), `inference/9-16-3/<path>`, and `inference/9-40-3/tract-f64`, `.../tract-f32`:
//! a `SimplePlan` of the optimised typed model, one `run` per inference with a fresh input
//! tensor, as a program calling tract once per control cycle would. `bench/lib.sh`'s machine
//! line is printed by `bench/inference.sh`, which wraps this.

use criterion::{criterion_group, criterion_main, Criterion};
use handeye_control::network::{Mlp, Simd};
use std::hint::black_box;
use std::path::Path;
use tract_core::internal::*;
use tract_core::ops::einsum::EinSum;
use tract_core::ops::math;

fn weights(name: &str) -> Mlp {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/weights")
        .join(name);
    Mlp::load(&p).expect("weights")
}

fn truncated(hidden: usize) -> Mlp {
    let mut doc = weights("default.json").to_document();
    doc.hidden = hidden;
    doc.w1.truncate(hidden);
    doc.b1.truncate(hidden);
    for row in doc.w2.iter_mut() {
        row.truncate(hidden);
    }
    Mlp::from_document(&doc, "bench").expect("truncated network")
}

const S: [f64; 3] = [0.01, -0.02, 0.1];
const V: [f64; 3] = [0.001, 0.002, -0.0001];
const DV: [f64; 3] = [0.1, -0.05, 0.01];

/// The same network as a tract typed model: y = ((x − mean) / scale · W1ᵀ + b1) → tanh
/// → · W2ᵀ + b2 → · out_scale + out_mean, in element type `T`.
fn tract_plan<T: Datum + Copy>(m: &Mlp, conv: fn(f64) -> T) -> TypedSimplePlan<TypedModel> {
    let h = m.hidden();
    let row = |v: &[f64]| {
        let data: Vec<T> = v.iter().map(|&x| conv(x)).collect();
        Tensor::from_shape(&[1, v.len()], &data).unwrap()
    };
    let mat = |r: usize, c: usize, f: &dyn Fn(usize, usize) -> f64| {
        let data: Vec<T> = (0..r * c).map(|n| conv(f(n / c, n % c))).collect();
        Tensor::from_shape(&[r, c], &data).unwrap()
    };
    let mut model = TypedModel::default();
    let x = model
        .add_source("x", TypedFact::dt_shape(T::datum_type(), [1, 9]))
        .unwrap();
    let c = |model: &mut TypedModel, name: &str, t: Tensor| model.add_const(name, t).unwrap();
    let in_mean = c(&mut model, "in_mean", row(m.in_mean.as_slice()));
    let in_scale = c(&mut model, "in_scale", row(m.in_scale.as_slice()));
    let w1t = c(&mut model, "w1t", mat(9, h, &|i, k| m.w1[(k, i)]));
    let b1 = c(&mut model, "b1", row(m.b1.as_slice()));
    let w2t = c(&mut model, "w2t", mat(h, 3, &|k, o| m.w2[(o, k)]));
    let b2 = c(&mut model, "b2", row(m.b2.as_slice()));
    let out_scale = c(&mut model, "out_scale", row(m.out_scale.as_slice()));
    let out_mean = c(&mut model, "out_mean", row(m.out_mean.as_slice()));
    let w = |model: &mut TypedModel, name: &str, op: Box<dyn TypedOp>, i: &[OutletId]| {
        model.wire_node(name, op, i).unwrap()[0]
    };
    let mm = || -> Box<dyn TypedOp> {
        Box::new(EinSum::new("mk,kn->mn".parse().unwrap(), T::datum_type()))
    };
    let v = w(&mut model, "sub", Box::new(math::sub()), &[x, in_mean]);
    let v = w(&mut model, "div", Box::new(math::div()), &[v, in_scale]);
    let v = w(&mut model, "mm1", mm(), &[v, w1t]);
    let v = w(&mut model, "add1", Box::new(math::add()), &[v, b1]);
    let v = w(&mut model, "tanh", Box::new(math::tanh()), &[v]);
    let v = w(&mut model, "mm2", mm(), &[v, w2t]);
    let v = w(&mut model, "add2", Box::new(math::add()), &[v, b2]);
    let v = w(&mut model, "mul", Box::new(math::mul()), &[v, out_scale]);
    let v = w(&mut model, "add3", Box::new(math::add()), &[v, out_mean]);
    model.set_output_outlets(&[v]).unwrap();
    model.into_optimized().unwrap().into_runnable().unwrap()
}

fn tract_run<T: Datum + Copy>(
    plan: &TypedSimplePlan<TypedModel>,
    conv: fn(f64) -> T,
    x: [f64; 9],
) -> TVec<TValue> {
    let input = tensor2(&[x.map(conv)]);
    plan.run(tvec!(input.into_tvalue())).unwrap()
}

fn inference(c: &mut Criterion) {
    let mut g = c.benchmark_group("inference");
    let x = [S[0], S[1], S[2], V[0], V[1], V[2], DV[0], DV[1], DV[2]];
    for (name, net) in [
        ("9-40-3", weights("default.json")),
        ("9-16-3", truncated(16)),
    ] {
        let auto = net.simd();
        for path in Simd::all_supported() {
            let mut net = net.clone();
            net.set_simd(path).unwrap();
            g.bench_function(format!("{name}/{path}"), |b| {
                b.iter(|| net.forward(black_box(S), black_box(V), black_box(DV)))
            });
        }
        if name == "9-40-3" {
            let mut net = net.clone();
            g.bench_function(format!("{name}/auto ({auto})"), |b| {
                b.iter(|| net.forward(black_box(S), black_box(V), black_box(DV)))
            });
            // tract agrees with ours (a check that both compute the same network).
            let mut ours = net.clone();
            let y = ours.forward(S, V, DV);
            let f64_plan = tract_plan::<f64>(&net, |v| v);
            let out = tract_run::<f64>(&f64_plan, |v| v, x);
            let t = out[0].as_slice::<f64>().unwrap();
            for o in 0..3 {
                assert!(
                    (t[o] - y[o]).abs() <= 1e-12 * net.out_scale[o],
                    "{t:?} vs {y:?}"
                );
            }
            g.bench_function(format!("{name}/tract-f64"), |b| {
                b.iter(|| tract_run::<f64>(&f64_plan, |v| v, black_box(x)))
            });
            let f32_plan = tract_plan::<f32>(&net, |v| v as f32);
            g.bench_function(format!("{name}/tract-f32"), |b| {
                b.iter(|| tract_run::<f32>(&f32_plan, |v| v as f32, black_box(x)))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, inference);
criterion_main!(benches);
