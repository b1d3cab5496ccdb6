//! `handeyectl adapt`: the `network-adaptive` mapping's online correction G (docs/method.md
//! §11): show it, reset it (back to the trained network), or save the refined network as a
//! weights file that `handeyed --weights` loads like any other.
//!
//! Saving happens here, not in the daemon: the daemon reports G and the fingerprint of the
//! network it applies to in its status (contract 7), and the client folds G into the output
//! layer of the same network read from `--weights` ([`Mlp::with_output_correction`], exact).
//! The fingerprint check refuses a weights file that is not the daemon's network.

use crate::conn::{result_message, Conn, ConnArgs};
use anyhow::{bail, Context};
use handeye_contract::ipc::{adapt_state, result, Request, RequestKind, Status};
use handeye_control::network::Mlp;
use std::path::PathBuf;

/// The default network, as compiled into `handeyed` (`mapping.weights = "builtin"`).
const BUILTIN_WEIGHTS: &str = include_str!("../../config/weights/default.json");

/// `handeyectl adapt ...`.
#[derive(Debug, clap::Subcommand)]
pub enum AdaptCmd {
    /// Show the correction: how far it has moved from the trained network, G, the counts.
    Show {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Drop the correction: the daemon goes back to the trained network (G = I).
    Reset,
    /// Save the refined network (the daemon's network with G folded into its output layer) as a
    /// weights file.
    Save {
        /// The weights file to write.
        #[arg(long)]
        out: PathBuf,
        /// The network the daemon runs: "builtin" or its weights file (`--weights` of
        /// `handeyed`). Checked against the daemon's fingerprint.
        #[arg(long, default_value = "builtin")]
        weights: String,
    },
}

fn adaptive_status(conn: &Conn) -> anyhow::Result<Status> {
    let s = conn.request(Request::default())?.status;
    if s.adapt_state == adapt_state::OFF {
        bail!("{}", result_message(result::NOT_ADAPTIVE));
    }
    Ok(s)
}

fn gain(s: &Status) -> [[f64; 3]; 3] {
    let g = &s.adapt_gain;
    [[g[0], g[1], g[2]], [g[3], g[4], g[5]], [g[6], g[7], g[8]]]
}

/// Runs the subcommand.
pub fn run(conn: &ConnArgs, c: &AdaptCmd) -> anyhow::Result<()> {
    let conn = Conn::open(conn)?;
    match c {
        AdaptCmd::Show { json } => {
            let s = adaptive_status(&conn)?;
            if *json {
                println!("{}", crate::status_cmd::adapt_json(&s));
            } else {
                print!("{}", crate::status_cmd::adapt_text(&s));
            }
        }
        AdaptCmd::Reset => {
            let r = conn.request(Request {
                kind: RequestKind::ResetAdaptation as u32,
                ..Default::default()
            })?;
            if r.result != result::OK {
                bail!("{}", result_message(r.result));
            }
            println!("correction reset: the daemon tracks with the trained network again");
        }
        AdaptCmd::Save { out, weights } => {
            let s = adaptive_status(&conn)?;
            let base = if weights == "builtin" {
                Mlp::from_json(BUILTIN_WEIGHTS, "<builtin weights>")?
            } else {
                Mlp::load(std::path::Path::new(weights))?
            };
            if base.fingerprint() != s.weights_fingerprint {
                bail!(
                    "--weights {weights}: not the network the daemon runs (fingerprint {:016x}, \
                     the daemon's {:016x}); pass the file handeyed was started with",
                    base.fingerprint(),
                    s.weights_fingerprint
                );
            }
            let g = gain(&s);
            if !g.iter().flatten().all(|x| x.is_finite()) {
                bail!("the daemon reports a non-finite correction {g:?}");
            }
            let mut refined = base.with_output_correction(&g);
            refined.training.source = format!(
                "{} refined online by network-adaptive: G = {g:?} (|G - I|_F = {:.4}, {} updates)",
                if refined.training.source.is_empty() {
                    weights.as_str()
                } else {
                    refined.training.source.as_str()
                },
                s.adapt_correction,
                s.adapt_updates
            );
            refined
                .save(out)
                .with_context(|| format!("writing {}", out.display()))?;
            // Read it back as handeyed would.
            Mlp::load(out).with_context(|| format!("reading back {}", out.display()))?;
            println!(
                "refined network written to {} (|G - I|_F = {:.4}); start handeyed with --weights {}",
                out.display(),
                s.adapt_correction,
                out.display()
            );
        }
    }
    Ok(())
}
