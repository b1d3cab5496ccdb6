//! Lists an iceoryx2 instance's files with the state of their nodes, and the leftovers the
//! housekeeping would remove (a diagnostic): `iox_files <root> <prefix> [sweep N]`. With
//! `sweep N` it creates a node on the instance and runs N housekeeping rounds a second apart.
use handeye_contract::iox_files::{list_nodes, Housekeeping, Instance, Kind, Listed, Sweeper};
use handeye_contract::ipc::IpcSettings;
use iceoryx2::prelude::*;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        eprintln!("usage: iox_files <root> <prefix> [sweep N]");
        std::process::exit(2);
    }
    let settings = IpcSettings {
        iceoryx2_root: a[1].clone(),
        iceoryx2_prefix: a[2].clone(),
        ..Default::default()
    };
    set_log_level(LogLevel::Error);
    if a.get(3).map(String::as_str) == Some("sweep") {
        let n: usize = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(3);
        let node = settings.node("iox_files_probe").expect("node");
        let mut hk = Housekeeping::new(&settings, &node).expect("housekeeping");
        for _ in 0..n {
            let r = hk.run(&node);
            for l in &r.sweep.removed {
                println!("removed {:?} {}", l.reason, l.path.display());
            }
            for id in &r.sweep.repaired {
                println!("repaired dead node {id}");
            }
            println!("cleaned {} dead nodes; {:?}", r.cleaned, r.usage);
            std::thread::sleep(std::time::Duration::from_secs(1));
        }
    }
    let cfg = settings.iceoryx2_config().expect("config");
    let listed = list_nodes(&cfg).expect("node list");
    let inst = Instance::of(&settings);
    let files = inst.files();
    for f in &files {
        let node = match f.kind {
            Kind::NodeMonitor { node }
            | Kind::NodeDetails { node }
            | Kind::ServiceTag { node }
            | Kind::PortTag { node, .. }
            | Kind::NodeOther { node } => Some(node),
            _ => None,
        };
        let st: Option<Listed> = node.and_then(|n| listed.get(&n).copied());
        println!("{st:?} {:?} {} {}", f.kind, f.bytes, f.path.display());
    }
    let s = Sweeper::new(inst, None);
    for c in s.candidates(&files, &listed, std::time::SystemTime::now()) {
        println!("CANDIDATE {:?} {}", c.reason, c.path.display());
    }
}
