//! How far a weights file's network is from the simulated plant's calibrated Jacobian:
//! N(s, 0)·J(s) at a few features (I for an exact network; the correction network-adaptive
//! should learn there is its inverse, `docs/method.md` §11).
//!
//! `cargo run --release -p handeye-config --example jacobian_error -- WEIGHTS [PLANT_TOML
//! [X,Y,Z ...]] [--matrix]` (the plant defaults to `sim-plant`'s built-in one, the mount the built-in
//! network was trained on, also when PLANT_TOML is `-`; the features default to a few near the
//! trained target; `--matrix` prints N·J whole).

use handeye_config::plant::PlantConfig;
use handeye_control::network::Mlp;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(weights) = args.first() else {
        return Err("usage: jacobian_error WEIGHTS [PLANT_TOML]".into());
    };
    let mut net = Mlp::from_json(&std::fs::read_to_string(weights)?, weights)?;
    let plant_file = args.get(1).filter(|a| a.as_str() != "-").map(Path::new);
    let plant = PlantConfig::from_file(plant_file, &Default::default())?;
    let oracle = plant.oracle();
    let mut given = Vec::new();
    for a in args.iter().skip(2).filter(|a| a.as_str() != "--matrix") {
        let v: Vec<f64> = a
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("feature {a:?}: {e} (want X,Y,Z)"))?;
        let [x, y, z] = v[..] else {
            return Err(format!("feature {a:?}: want three numbers X,Y,Z").into());
        };
        given.push([x, y, z]);
    }
    let defaults = [
        [0.0, 0.0, 0.1],
        [0.01, -0.01, 0.1],
        [0.02, -0.02, 0.095],
        [0.035, -0.011, 0.094],
        [-0.03, 0.02, 0.105],
        [0.05, 0.03, 0.11],
        [0.0, 0.04, 0.1],
    ];
    for s in if given.is_empty() {
        defaults.to_vec()
    } else {
        given
    } {
        let Some(j) = oracle.hand_jacobian(s) else {
            println!("s = {s:?}: no Jacobian (behind the camera)");
            continue;
        };
        let n = net.dv_jacobian(s, [0.0; 3]);
        let m: [[f64; 3]; 3] = std::array::from_fn(|r| {
            std::array::from_fn(|c| (0..3).map(|k| n[r][k] * j[k][c]).sum())
        });
        let e = (0..9)
            .map(|i| {
                let (r, c) = (i / 3, i % 3);
                let d = m[r][c] - if r == c { 1.0 } else { 0.0 };
                d * d
            })
            .sum::<f64>()
            .sqrt();
        println!(
            "s = [{:+.3}, {:+.3}, {:.3}]  |N·J − I|_F = {e:.3}  diagonal {:.3} {:.3} {:.3}",
            s[0], s[1], s[2], m[0][0], m[1][1], m[2][2]
        );
        if args.iter().any(|a| a == "--matrix") {
            for row in &m {
                println!("    [{:+.3}, {:+.3}, {:+.3}]", row[0], row[1], row[2]);
            }
        }
    }
    Ok(())
}
