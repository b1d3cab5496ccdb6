//! The sweeper against a real iceoryx2 instance (a node with publishers, a subscriber, a
//! server and their services, each test under a root and prefix of its own), and against
//! leftovers written the way a killed process leaves them.

use super::*;
use crate::ipc::{self, qos, service, Command, FeatureSample, IpcSettings};
use std::collections::{HashMap, HashSet};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::SystemTime;

static N: AtomicU32 = AtomicU32::new(0);

/// Settings with a fresh root (under the temp dir) and prefix.
fn settings(name: &str) -> IpcSettings {
    let n = N.fetch_add(1, Ordering::SeqCst);
    let root = std::env::temp_dir()
        .join("handeye-iox-files")
        .join(format!("{name}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    IpcSettings {
        service_prefix: format!("t{}_{n}/", std::process::id()),
        iceoryx2_prefix: format!("hxf{}_{n}_", std::process::id()),
        iceoryx2_root: root.display().to_string(),
    }
}

/// Sets every file's modification time an hour back, as if it had been there long.
fn age(files: &[IoxFile]) {
    let then = SystemTime::now() - Duration::from_secs(3600);
    for f in files {
        // Finished tags are read-only, an unfinished token write-only: set_modified needs
        // either as the owner.
        let h = std::fs::File::open(&f.path)
            .or_else(|_| std::fs::OpenOptions::new().write(true).open(&f.path));
        if let Ok(h) = h {
            let _ = h.set_modified(then);
        }
    }
}

fn listed(s: &IpcSettings) -> HashMap<u128, Listed> {
    list_nodes(&s.iceoryx2_config().unwrap()).expect("node list")
}

fn paths(files: &[IoxFile]) -> Vec<PathBuf> {
    files.iter().map(|f| f.path.clone()).collect()
}

#[test]
fn a_live_nodes_files_are_never_swept_however_old() {
    let s = settings("live");
    let node = s.node("live").unwrap();
    let features =
        ipc::open_stream::<FeatureSample>(&node, &s, service::FEATURES, qos::LATEST_BUFFER)
            .unwrap();
    let commands =
        ipc::open_stream::<Command>(&node, &s, service::COMMANDS, qos::LATEST_BUFFER).unwrap();
    let _pub = features.publisher_builder().create().unwrap();
    let _sub = features.subscriber_builder().create().unwrap();
    let _cmd = commands.publisher_builder().create().unwrap();
    let control = ipc::open_control(&node, &s).unwrap();
    let _server = control.server_builder().create().unwrap();
    let inst = Instance::of(&s);
    let before = inst.files();
    assert!(
        before
            .iter()
            .any(|f| matches!(f.kind, Kind::DataSegment { .. })),
        "the node has data segments: {before:?}"
    );
    assert!(before.iter().any(|f| f.kind == Kind::Service));
    age(&before);
    let mut sw = Sweeper::new(inst.clone(), Some(node.id().value()));
    for _ in 0..3 {
        let r = sw.sweep(&listed(&s));
        assert!(r.removed.is_empty(), "removed from a live node: {r:?}");
        assert!(r.repaired.is_empty());
    }
    // Even with the node list unknown (every node unlisted), a live node's token is held open,
    // and its segments are tagged: nothing of it is a candidate.
    let c = sw.candidates(&inst.files(), &HashMap::new(), SystemTime::now());
    assert!(c.is_empty(), "{c:?}");
    // The service ids read from the static configs name the dynamic configs.
    let ids: HashSet<u128> = before
        .iter()
        .filter(|f| f.kind == Kind::Service)
        .filter_map(|f| unique_service_id(&std::fs::read_to_string(&f.path).unwrap()))
        .collect();
    let dynamic: Vec<u128> = before
        .iter()
        .filter_map(|f| match f.kind {
            Kind::DynamicConfig { service } => Some(service),
            _ => None,
        })
        .collect();
    assert!(!dynamic.is_empty());
    for d in dynamic {
        assert!(
            ids.contains(&d),
            "dynamic config {d} has no static config in {ids:?}"
        );
    }
    assert_eq!(paths(&inst.files()), paths(&before), "files changed");
    let u = inst.usage();
    assert_eq!(u.files as usize, before.len());
    assert!(u.segments > 0 && u.segment_bytes > 0 && u.bytes >= u.segment_bytes);
}

/// Writes `path` empty with `mode`.
fn touch(path: &Path, mode: u32) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, b"").unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[test]
fn leftovers_of_killed_start_ups_are_swept_on_their_second_sighting_and_no_others() {
    let s = settings("leftovers");
    let shm = PathBuf::from(&s.iceoryx2_root).join("shm");
    std::fs::create_dir_all(&shm).unwrap();
    let node = s.node("sweeper").unwrap();
    let mut inst = Instance::of(&s);
    // Shared memory of this test lives in a directory of its own.
    inst.shm = shm.clone();
    let p = &s.iceoryx2_prefix;
    let root = PathBuf::from(&s.iceoryx2_root);
    let nodes = root.join("nodes");
    // A node directory without a token (killed between the two).
    let no_token = nodes.join("111").join(format!("{p}node.details"));
    touch(&no_token, 0o400);
    // A token stuck "starting" (killed while creating it; its files still have iceoryx2's
    // initial mode, write-only), with its details.
    let stuck: Vec<PathBuf> = ["", "_context", "_owner_lock"]
        .iter()
        .map(|x| nodes.join(format!("{p}222.node_monitor{x}")))
        .collect();
    for f in &stuck {
        touch(f, 0o200);
    }
    let stuck_details = nodes.join("222").join(format!("{p}node.details"));
    touch(&stuck_details, 0o400);
    // A data segment and a connection of ports nobody tags; a static config nobody tags;
    // connections between a port nobody tags and a live one, and between two live ones (tags
    // in the sweeper's own node's directory below).
    let segment = shm.join(format!("{p}0354a2_333.data"));
    let connection = shm.join(format!("{p}b9fc73_333_444.connection"));
    touch(&segment, 0o600);
    touch(&connection, 0o600);
    // Shared memory of live ports has a size; an empty one (its creator killed before giving
    // it one) is swept even between live ports.
    let live_port = 987_654_321u128;
    let live_tag = nodes
        .join(node.id().value().to_string())
        .join(format!("{p}{live_port}.port_tag"));
    touch(&live_tag, 0o400);
    let live_port2 = 987_654_322u128;
    let live_tag2 = nodes
        .join(node.id().value().to_string())
        .join(format!("{p}{live_port2}.port_tag"));
    touch(&live_tag2, 0o400);
    let to_live = shm.join(format!("{p}b9fc73_333_{live_port}.connection"));
    let from_live = shm.join(format!("{p}b9fc73_{live_port}_333.connection"));
    let between_live = shm.join(format!("{p}b9fc73_{live_port}_{live_port2}.connection"));
    touch(&to_live, 0o600);
    touch(&from_live, 0o600);
    std::fs::write(&between_live, b"x").unwrap();
    let empty_between_live = shm.join(format!("{p}b9fc73_{live_port2}_{live_port}.connection"));
    touch(&empty_between_live, 0o600);
    let service = root.join("services").join(format!("{p}deadbeef.service"));
    std::fs::create_dir_all(root.join("services")).unwrap();
    std::fs::write(
        &service,
        "service_hash = \"deadbeef\"\n[unique_service_id]\npayload_value = 9\nunique_value = 1\n",
    )
    .unwrap();
    // A dynamic config whose static config is gone, one whose static config is there (a
    // service in use: its static config is tagged by the sweeper's node), and an empty node
    // directory.
    let kept_service = root.join("services").join(format!("{p}cafe.service"));
    std::fs::write(
        &kept_service,
        "service_hash = \"cafe\"\n[unique_service_id]\npayload_value = 7\nunique_value = 1\n",
    )
    .unwrap();
    let kept_tag = nodes
        .join(node.id().value().to_string())
        .join(format!("{p}cafe.service_tag"));
    touch(&kept_tag, 0o400);
    let kept_dynamic = shm.join(format!("{p}112437_{}.dynamic", 7u128 | 1u128 << 64));
    let orphan_dynamic = shm.join(format!("{p}112437_{}.dynamic", 8u128 | 1u128 << 64));
    std::fs::write(&kept_dynamic, b"x").unwrap();
    touch(&orphan_dynamic, 0o600);
    let empty_dir = nodes.join("888");
    std::fs::create_dir_all(&empty_dir).unwrap();
    // Another instance's identical leftovers (a prefix that merely starts like ours, too).
    let other = format!("{}x_", p.trim_end_matches('_'));
    let foreign = [
        nodes.join("555").join(format!("{other}node.details")),
        shm.join(format!("{other}0354a2_666.data")),
        root.join("services")
            .join(format!("{other}deadbeef.service")),
        nodes.join(format!("{other}777.node_monitor")),
    ];
    for f in &foreign {
        touch(f, 0o600);
    }
    let files = inst.files();
    assert!(
        !files.iter().any(|f| foreign.contains(&f.path)),
        "another prefix's files are not the instance's"
    );
    age(&files);
    let mut sw = Sweeper::new(inst.clone(), Some(node.id().value()));
    let first = sw.sweep(&listed(&s));
    assert!(first.removed.is_empty(), "first sighting: {first:?}");
    let second = sw.sweep(&listed(&s));
    let removed: HashSet<PathBuf> = second.removed.iter().map(|l| l.path.clone()).collect();
    assert!(
        between_live.exists(),
        "a connection between live ports was removed"
    );
    assert!(kept_dynamic.exists() && kept_service.exists());
    assert!(!empty_dir.exists(), "the empty node directory is left");
    let expected: HashSet<PathBuf> = [
        &no_token,
        &stuck_details,
        &segment,
        &connection,
        &service,
        &to_live,
        &from_live,
        &empty_between_live,
        &orphan_dynamic,
        &empty_dir,
    ]
    .into_iter()
    .chain(&stuck)
    .cloned()
    .collect();
    assert_eq!(removed, expected, "{second:?}");
    assert!(!nodes.join("111").exists() && !nodes.join("222").exists());
    for f in &foreign {
        assert!(f.exists(), "{} was removed", f.display());
    }
    assert_eq!(sw.removed as usize, expected.len());
    // The sweeper's own node is untouched and still listed alive.
    assert_eq!(listed(&s).get(&node.id().value()), Some(&Listed::Alive));
    assert!(live_tag.exists());
    std::fs::remove_file(&live_tag).unwrap();
    std::fs::remove_file(&live_tag2).unwrap();
    std::fs::remove_file(&kept_tag).unwrap();
}

#[test]
fn a_young_leftover_waits_for_the_grace_period() {
    let s = settings("young");
    let shm = PathBuf::from(&s.iceoryx2_root).join("shm");
    let mut inst = Instance::of(&s);
    inst.shm = shm.clone();
    let segment = shm.join(format!("{}0354a2_333.data", s.iceoryx2_prefix));
    touch(&segment, 0o600);
    let mut sw = Sweeper::new(inst, None);
    for _ in 0..3 {
        assert!(sw.sweep(&HashMap::new()).removed.is_empty());
    }
    assert!(segment.exists());
}

#[test]
fn a_dead_node_whose_cleanup_an_unfinished_tag_blocks_is_repaired_and_removed() {
    // A node killed while it created a service tag: iceoryx2 cannot list the unfinished tag,
    // so its cleanup removes the details, cannot remove the directory, and from then on looks
    // for the node under the default root (the details are gone): it is never removed.
    let s = settings("unfinished");
    let dead_id;
    {
        // A node cannot play dead in this process (its locks live as long as the process):
        // a child process creates it and is SIGKILLed.
        let exe = std::env::current_exe().unwrap();
        let mut child = std::process::Command::new(exe)
            .args([
                "--exact",
                "iox_files::tests::helper_node_then_wait",
                "--nocapture",
                "--include-ignored",
            ])
            .env(
                "HANDEYE_IOX_FILES_HELPER",
                format!("{}|{}", s.iceoryx2_root, s.iceoryx2_prefix),
            )
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        loop {
            line.clear();
            assert!(
                std::io::BufRead::read_line(&mut out, &mut line).unwrap() > 0,
                "helper ended without a node id"
            );
            if let Some(id) = line.trim().strip_prefix("NODE ") {
                dead_id = id.parse::<u128>().unwrap();
                break;
            }
        }
        child.kill().unwrap();
        child.wait().unwrap();
    }
    let root = PathBuf::from(&s.iceoryx2_root);
    let dir = root.join("nodes").join(dead_id.to_string());
    // The state a killed tag creation and a first cleanup leave: an unfinished (empty, 0600)
    // service tag, and no details; then a housekeeper killed while it repaired them leaves an
    // empty details file (0644) or its temporary file.
    let tag = dir.join(format!("{}0cd481a0.service_tag", s.iceoryx2_prefix));
    touch(&tag, 0o600);
    let details = dir.join(format!("{}node.details", s.iceoryx2_prefix));
    std::fs::remove_file(&details).unwrap();
    touch(&details, 0o644);
    touch(
        &dir.join(format!("{}node.details.repair", s.iceoryx2_prefix)),
        0o600,
    );
    let node = s.node("cleaner").unwrap();
    let l = listed(&s);
    assert_eq!(l.get(&dead_id), Some(&Listed::Dead { details: false }));
    // iceoryx2 alone cannot remove it.
    node.try_cleanup_dead_nodes();
    assert_eq!(
        listed(&s).get(&dead_id),
        Some(&Listed::Dead { details: false })
    );
    let mut hk = Housekeeping::new(&s, &node).unwrap();
    let r = hk.run(&node);
    assert!(r.sweep.removed.iter().any(|x| x.path == tag), "{r:?}");
    assert_eq!(r.sweep.repaired, vec![dead_id]);
    assert_eq!(r.cleaned, 1, "{r:?}");
    assert_eq!(listed(&s).get(&dead_id), None);
    assert!(!dir.exists());
    assert!(
        !hk.sweeper()
            .instance()
            .files()
            .iter()
            .any(|f| f.path.to_string_lossy().contains(&dead_id.to_string())),
        "files of the dead node are left"
    );
}

/// Helper process for the test above: creates a node under `HANDEYE_IOX_FILES_HELPER`
/// (`root|prefix`), prints its id and waits to be killed. Without the variable it does nothing.
#[test]
#[ignore = "helper process"]
fn helper_node_then_wait() {
    let Ok(spec) = std::env::var("HANDEYE_IOX_FILES_HELPER") else {
        return;
    };
    let (root, prefix) = spec.split_once('|').unwrap();
    let s = IpcSettings {
        service_prefix: "helper/".into(),
        iceoryx2_prefix: prefix.into(),
        iceoryx2_root: root.into(),
    };
    let node = s.node("helper").unwrap();
    println!("NODE {}", node.id().value());
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

#[test]
fn shared_memory_is_left_alone_under_the_default_prefix() {
    // Another root with the default prefix: its /dev/shm files could be anybody's.
    let s = settings("default-prefix");
    let shm = PathBuf::from(&s.iceoryx2_root).join("shm");
    let inst = Instance {
        root: PathBuf::from(&s.iceoryx2_root),
        prefix: DEFAULT_PREFIX.into(),
        shm: shm.clone(),
    };
    let segment = shm.join(format!("{DEFAULT_PREFIX}0354a2_333.data"));
    touch(&segment, 0o600);
    let files = inst.files();
    age(&files);
    let sw = Sweeper::new(inst, None);
    assert!(sw
        .candidates(&files, &HashMap::new(), SystemTime::now())
        .is_empty());
}
