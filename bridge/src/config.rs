//! The bridge's configuration in two stages, as `handeye-config` does for the daemon and the
//! plant: a raw TOML document ([`RawBridgeConfig`], every key defaulted, unknown keys refused),
//! then a validated [`BridgeConfig`] whose invariants the rest relies on. Errors name the file,
//! the dotted key and the reason ([`ConfigError`]). Every key is documented in
//! `config/README.md` ("handeye-bridge") and in the commented TOML of [`BridgeConfig::to_toml`].

use handeye_config::{parse_toml, read_toml, Check, ConfigError, IpcOverrides, RawIpc};
use handeye_contract::ipc::{service, IpcSettings};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A publish-subscribe stream the bridge can carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Stream {
    /// `features` (`FeatureSample`), plant → daemon.
    Features,
    /// `commands` (`Command`), daemon → plant.
    Commands,
    /// `hand_state` (`HandState`), plant → daemon.
    HandState,
    /// `ground_truth` (`GroundTruth`), simulated plant → observers.
    GroundTruth,
    /// `status` (`Status`), daemon → observers.
    Status,
    /// `plant_latency` (`PlantLatency`), plant → daemon: the plant's end-to-end histograms, so
    /// that the daemon's report has `e2e` across hosts too.
    PlantLatency,
}

impl Stream {
    /// Every stream.
    pub const ALL: [Stream; 6] = [
        Stream::Features,
        Stream::Commands,
        Stream::HandState,
        Stream::GroundTruth,
        Stream::Status,
        Stream::PlantLatency,
    ];
    /// The iceoryx2 service suffix (and the Zenoh key's last segment).
    pub fn suffix(self) -> &'static str {
        match self {
            Stream::Features => service::FEATURES,
            Stream::Commands => service::COMMANDS,
            Stream::HandState => service::HAND_STATE,
            Stream::GroundTruth => service::GROUND_TRUTH,
            Stream::Status => service::STATUS,
            Stream::PlantLatency => service::PLANT_LATENCY,
        }
    }
}

/// A request-response service the bridge can carry, as Zenoh queries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Rpc {
    /// `control` (`Request` → `Response`).
    Control,
    /// `report` (`ReportRequest` → `ReportResponse`).
    Report,
}

impl Rpc {
    /// Every service.
    pub const ALL: [Rpc; 2] = [Rpc::Control, Rpc::Report];
    /// The iceoryx2 service suffix (and the Zenoh key's last segment).
    pub fn suffix(self) -> &'static str {
        match self {
            Rpc::Control => service::CONTROL,
            Rpc::Report => service::REPORT,
        }
    }
}

/// `[zenoh]`, raw.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawZenoh {
    /// A Zenoh configuration file (JSON5) for TLS, access control and anything else; empty for
    /// Zenoh's defaults. The keys below are applied on top of it.
    pub config_file: String,
    /// `peer` or `client`.
    pub mode: String,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`; empty for Zenoh's default (or the file's).
    pub listen: Vec<String>,
    /// Endpoints to connect to, e.g. `tcp/10.0.0.2:7447`.
    pub connect: Vec<String>,
    /// Multicast scouting (discovering peers on the LAN). Off: connect explicitly.
    pub multicast_scouting: bool,
    /// The key-expression prefix of this arm's keys, e.g. `handeye/arm1`; both bridges of a pair
    /// use the same one.
    pub key_prefix: String,
}

impl Default for RawZenoh {
    fn default() -> Self {
        Self {
            config_file: String::new(),
            mode: "peer".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            key_prefix: "handeye/arm".into(),
        }
    }
}

/// `[bridge]`, raw.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawBridge {
    /// This bridge's name, in its status key and its logs.
    pub name: String,
    /// Local streams published on Zenoh.
    pub export_streams: Vec<Stream>,
    /// Zenoh streams published locally.
    pub import_streams: Vec<Stream>,
    /// Local servers (a daemon here) answered as Zenoh queries.
    pub export_services: Vec<Rpc>,
    /// Remote servers offered locally by an iceoryx2 server that forwards to Zenoh.
    pub import_services: Vec<Rpc>,
    /// Depth of each bounded queue between the iceoryx2 side and the Zenoh side; a full queue
    /// sheds its oldest message.
    pub queue_depth: usize,
    /// Period of the local (iceoryx2) loop, microseconds.
    pub poll_interval_us: u64,
    /// How long a forwarded request waits for the remote server's answer, milliseconds.
    pub query_timeout_ms: u64,
    /// Period of the clock ping to the peer bridge, milliseconds.
    pub clock_ping_interval_ms: u64,
    /// Exchanges the clock estimate is taken from (the shortest round trip wins).
    pub clock_window: usize,
    /// The `bridge.name` of the peer whose clock this bridge maps from; empty: any peer
    /// (right only when the key prefix has one other bridge).
    pub clock_peer: String,
    /// After publishing an imported `features` sample, notify the `frame_event` service.
    pub notify_frame_event: bool,
    /// A file the bridge's status (JSON) is written to every `status_interval_ms`; empty: none.
    pub status_file: String,
    /// Period of the status (file, log line and the Zenoh status key), milliseconds.
    pub status_interval_ms: u64,
}

impl Default for RawBridge {
    fn default() -> Self {
        Self {
            name: "bridge".into(),
            export_streams: Vec::new(),
            import_streams: Vec::new(),
            export_services: Vec::new(),
            import_services: Vec::new(),
            queue_depth: 64,
            poll_interval_us: 200,
            query_timeout_ms: 1000,
            clock_ping_interval_ms: 200,
            clock_window: 32,
            clock_peer: String::new(),
            notify_frame_event: true,
            status_file: String::new(),
            status_interval_ms: 1000,
        }
    }
}

/// The whole file, raw.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawBridgeConfig {
    /// `[ipc]`, as for the other processes.
    pub ipc: RawIpc,
    /// `[zenoh]`.
    pub zenoh: RawZenoh,
    /// `[bridge]`.
    pub bridge: RawBridge,
}

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A peer: listens and connects.
    Peer,
    /// A client of a router or peer.
    Client,
}

/// Validated `[zenoh]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohSettings {
    /// Zenoh config file, if any.
    pub config_file: Option<String>,
    /// Session mode.
    pub mode: Mode,
    /// Listen endpoints.
    pub listen: Vec<String>,
    /// Connect endpoints.
    pub connect: Vec<String>,
    /// Multicast scouting on.
    pub multicast_scouting: bool,
    /// Key prefix, without a trailing `/`.
    pub key_prefix: String,
}

impl ZenohSettings {
    /// The key of a stream or service suffix, e.g. `handeye/arm1/features`.
    pub fn key(&self, suffix: &str) -> String {
        format!("{}/{suffix}", self.key_prefix)
    }
}

/// The validated configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeConfig {
    /// Where the local processes meet.
    pub ipc: IpcSettings,
    /// The Zenoh side.
    pub zenoh: ZenohSettings,
    /// Name.
    pub name: String,
    /// Exported streams.
    pub export_streams: Vec<Stream>,
    /// Imported streams.
    pub import_streams: Vec<Stream>,
    /// Exported services.
    pub export_services: Vec<Rpc>,
    /// Imported services.
    pub import_services: Vec<Rpc>,
    /// Queue depth.
    pub queue_depth: usize,
    /// Local loop period, ns.
    pub poll_interval_ns: u64,
    /// Query timeout, ms.
    pub query_timeout_ms: u64,
    /// Clock ping period, ms.
    pub clock_ping_interval_ms: u64,
    /// Clock window.
    pub clock_window: usize,
    /// The peer bridge whose clock is measured; `None`: whichever answers.
    pub clock_peer: Option<String>,
    /// Notify `frame_event` after each imported feature sample.
    pub notify_frame_event: bool,
    /// Status file, if any.
    pub status_file: Option<String>,
    /// Status period, ms.
    pub status_interval_ms: u64,
}

fn key_chars_ok(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./".contains(c))
        && !s.starts_with('/')
        && !s.ends_with('/')
        && !s.contains("//")
}

fn no_duplicates<T: Ord + Copy + core::fmt::Debug>(
    c: &Check,
    key: &str,
    v: &[T],
) -> Result<(), ConfigError> {
    let mut s = v.to_vec();
    s.sort();
    if let Some(w) = s.windows(2).find(|w| w[0] == w[1]) {
        return Err(c.err(key, format!("{:?} is listed twice", w[0])));
    }
    Ok(())
}

fn int_range(c: &Check, key: &str, v: u64, lo: u64, hi: u64) -> Result<u64, ConfigError> {
    if v < lo || v > hi {
        return Err(c.err(key, format!("{v} is outside [{lo}, {hi}]")));
    }
    Ok(v)
}

impl RawBridgeConfig {
    /// Validates the document; `file` names it in errors.
    pub fn validate(&self, file: &str) -> Result<BridgeConfig, ConfigError> {
        let c = Check::new(file);
        let ipc = self.ipc.validate(&c)?;
        let z = &self.zenoh;
        let mode = match z.mode.as_str() {
            "peer" => Mode::Peer,
            "client" => Mode::Client,
            other => {
                return Err(c.err(
                    "zenoh.mode",
                    format!("{other:?} is not \"peer\" or \"client\""),
                ))
            }
        };
        for (key, list) in [("zenoh.listen", &z.listen), ("zenoh.connect", &z.connect)] {
            for (i, e) in list.iter().enumerate() {
                let ok = e.split_once('/').is_some_and(|(proto, addr)| {
                    !proto.is_empty() && !addr.is_empty() && !e.chars().any(char::is_whitespace)
                });
                if !ok {
                    return Err(c.err(
                        &format!("{key}[{i}]"),
                        format!("{e:?} is not a Zenoh endpoint such as \"tcp/10.0.0.2:7447\""),
                    ));
                }
            }
        }
        if mode == Mode::Client && z.connect.is_empty() && z.config_file.is_empty() {
            return Err(c.err(
                "zenoh.connect",
                "a client must connect somewhere: give an endpoint (or a zenoh.config_file)",
            ));
        }
        if !key_chars_ok(&z.key_prefix) {
            return Err(c.err(
                "zenoh.key_prefix",
                "must be non-empty, use only letters, digits, '_', '-', '.', '/', and neither \
                 start nor end with '/' nor contain '//'",
            ));
        }
        let b = &self.bridge;
        if b.name.is_empty()
            || !b
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "_-.".contains(ch))
        {
            return Err(c.err(
                "bridge.name",
                "must be non-empty and use only letters, digits, '_', '-', '.'",
            ));
        }
        if !b.clock_peer.is_empty()
            && (b.clock_peer == b.name
                || !b
                    .clock_peer
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || "_-.".contains(ch)))
        {
            return Err(c.err(
                "bridge.clock_peer",
                "must be another bridge's bridge.name (letters, digits, '_', '-', '.'), or empty",
            ));
        }
        no_duplicates(&c, "bridge.export_streams", &b.export_streams)?;
        no_duplicates(&c, "bridge.import_streams", &b.import_streams)?;
        no_duplicates(&c, "bridge.export_services", &b.export_services)?;
        no_duplicates(&c, "bridge.import_services", &b.import_services)?;
        if let Some(s) = b
            .import_streams
            .iter()
            .find(|s| b.export_streams.contains(s))
        {
            return Err(c.err(
                "bridge.import_streams",
                format!(
                    "{:?} is also in bridge.export_streams: a bridge would echo its own samples",
                    s.suffix()
                ),
            ));
        }
        if let Some(s) = b
            .import_services
            .iter()
            .find(|s| b.export_services.contains(s))
        {
            return Err(c.err(
                "bridge.import_services",
                format!(
                    "{:?} is also in bridge.export_services: this bridge would serve its own requests",
                    s.suffix()
                ),
            ));
        }
        if b.export_streams.is_empty()
            && b.import_streams.is_empty()
            && b.export_services.is_empty()
            && b.import_services.is_empty()
        {
            return Err(c.err(
                "bridge",
                "nothing to bridge: list streams or services in bridge.export_streams, \
                 bridge.import_streams, bridge.export_services or bridge.import_services",
            ));
        }
        let queue_depth = int_range(&c, "bridge.queue_depth", b.queue_depth as u64, 1, 65_536)?;
        let poll = int_range(
            &c,
            "bridge.poll_interval_us",
            b.poll_interval_us,
            10,
            100_000,
        )?;
        let qt = int_range(
            &c,
            "bridge.query_timeout_ms",
            b.query_timeout_ms,
            10,
            60_000,
        )?;
        let ping = int_range(
            &c,
            "bridge.clock_ping_interval_ms",
            b.clock_ping_interval_ms,
            10,
            60_000,
        )?;
        let window = int_range(&c, "bridge.clock_window", b.clock_window as u64, 1, 4096)?;
        let st = int_range(
            &c,
            "bridge.status_interval_ms",
            b.status_interval_ms,
            10,
            600_000,
        )?;
        Ok(BridgeConfig {
            ipc,
            zenoh: ZenohSettings {
                config_file: (!z.config_file.is_empty()).then(|| z.config_file.clone()),
                mode,
                listen: z.listen.clone(),
                connect: z.connect.clone(),
                multicast_scouting: z.multicast_scouting,
                key_prefix: z.key_prefix.clone(),
            },
            name: b.name.clone(),
            export_streams: b.export_streams.clone(),
            import_streams: b.import_streams.clone(),
            export_services: b.export_services.clone(),
            import_services: b.import_services.clone(),
            queue_depth: queue_depth as usize,
            poll_interval_ns: poll * 1_000,
            query_timeout_ms: qt,
            clock_ping_interval_ms: ping,
            clock_window: window as usize,
            clock_peer: (!b.clock_peer.is_empty()).then(|| b.clock_peer.clone()),
            notify_frame_event: b.notify_frame_event,
            status_file: (!b.status_file.is_empty()).then(|| b.status_file.clone()),
            status_interval_ms: st,
        })
    }
}

impl BridgeConfig {
    /// Reads and validates a file, `--prefix`/`--iox-root` applied on top.
    pub fn from_file(path: &Path, overrides: &IpcOverrides) -> Result<Self, ConfigError> {
        let mut raw: RawBridgeConfig = read_toml(path)?;
        overrides.apply(&mut raw.ipc);
        raw.validate(&path.display().to_string())
    }

    /// Parses and validates TOML text.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        let raw: RawBridgeConfig = parse_toml(text, file)?;
        raw.validate(file)
    }

    /// The configuration as commented TOML (`handeye-bridge --print-config`); it reads back
    /// to the same configuration.
    pub fn to_toml(&self) -> String {
        let q = |s: &str| serde_json::to_string(s).expect("string");
        let list = |v: Vec<&str>| {
            format!(
                "[{}]",
                v.iter().map(|s| q(s)).collect::<Vec<_>>().join(", ")
            )
        };
        let streams = |v: &[Stream]| list(v.iter().map(|s| s.suffix()).collect());
        let rpcs = |v: &[Rpc]| list(v.iter().map(|s| s.suffix()).collect());
        let z = &self.zenoh;
        format!(
            "# handeye-bridge configuration (config/README.md, \"handeye-bridge\")\n\
             [ipc]\n\
             # Prefix of every local iceoryx2 service name.\n\
             service_prefix = {}\n\
             # iceoryx2 resource-name prefix (global.prefix).\n\
             iceoryx2_prefix = {}\n\
             # iceoryx2 root directory; empty = iceoryx2's default (/tmp/iceoryx2/).\n\
             iceoryx2_root = {}\n\n\
             [zenoh]\n\
             # Zenoh config file (JSON5: TLS, access control); empty = Zenoh's defaults.\n\
             config_file = {}\n\
             # \"peer\" or \"client\".\n\
             mode = {}\n\
             # Endpoints to listen on / to connect to, e.g. \"tcp/10.0.0.2:7447\".\n\
             listen = {}\n\
             connect = {}\n\
             # Multicast scouting; off = connect explicitly.\n\
             multicast_scouting = {}\n\
             # Key-expression prefix of this arm's keys (the same on both bridges of a pair).\n\
             key_prefix = {}\n\n\
             [bridge]\n\
             # Name in the status key and the logs.\n\
             name = {}\n\
             # Streams: features, commands, hand_state, ground_truth, status, plant_latency.\n\
             # Local streams published on Zenoh.\n\
             export_streams = {}\n\
             # Zenoh streams published locally.\n\
             import_streams = {}\n\
             # Services: control, report. Local servers answered as Zenoh queries.\n\
             export_services = {}\n\
             # Remote servers offered locally.\n\
             import_services = {}\n\
             # Depth of each bounded queue; a full queue sheds its oldest message.\n\
             queue_depth = {}\n\
             # Period of the local iceoryx2 loop, microseconds.\n\
             poll_interval_us = {}\n\
             # How long a forwarded request waits for its answer, milliseconds.\n\
             query_timeout_ms = {}\n\
             # Period of the clock ping to the peer bridge, milliseconds.\n\
             clock_ping_interval_ms = {}\n\
             # Ping exchanges the clock offset is estimated from (shortest round trip wins).\n\
             clock_window = {}\n\
             # The peer bridge (its name) whose clock is measured; empty = whichever answers.\n\
             clock_peer = {}\n\
             # Notify frame_event after each imported features sample.\n\
             notify_frame_event = {}\n\
             # Status JSON file, rewritten every status_interval_ms; empty = none.\n\
             status_file = {}\n\
             # Period of the status (file, log line, Zenoh status key), milliseconds.\n\
             status_interval_ms = {}\n",
            q(&self.ipc.service_prefix),
            q(&self.ipc.iceoryx2_prefix),
            q(&self.ipc.iceoryx2_root),
            q(z.config_file.as_deref().unwrap_or("")),
            q(match z.mode {
                Mode::Peer => "peer",
                Mode::Client => "client",
            }),
            list(z.listen.iter().map(String::as_str).collect()),
            list(z.connect.iter().map(String::as_str).collect()),
            z.multicast_scouting,
            q(&z.key_prefix),
            q(&self.name),
            streams(&self.export_streams),
            streams(&self.import_streams),
            rpcs(&self.export_services),
            rpcs(&self.import_services),
            self.queue_depth,
            self.poll_interval_ns / 1_000,
            self.query_timeout_ms,
            self.clock_ping_interval_ms,
            self.clock_window,
            q(self.clock_peer.as_deref().unwrap_or("")),
            self.notify_frame_event,
            q(self.status_file.as_deref().unwrap_or("")),
            self.status_interval_ms,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = "[zenoh]\nkey_prefix = \"handeye/arm1\"\nlisten = [\"tcp/127.0.0.1:7447\"]\n\
                      [bridge]\nexport_streams = [\"features\"]\nimport_streams = [\"commands\"]\n";

    fn err(text: &str) -> String {
        BridgeConfig::from_toml(text, "b.toml")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_minimal_file_validates() {
        let c = BridgeConfig::from_toml(OK, "b.toml").unwrap();
        assert_eq!(c.export_streams, vec![Stream::Features]);
        assert_eq!(
            c.zenoh.key(Stream::Features.suffix()),
            "handeye/arm1/features"
        );
        assert_eq!(c.poll_interval_ns, 200_000);
    }

    #[test]
    fn errors_name_file_key_and_reason() {
        let e = err("[bridge]\nexport_streams = [\"features\"]\nqueue_depth = 0\n");
        assert!(
            e.contains("b.toml") && e.contains("bridge.queue_depth") && e.contains("outside"),
            "{e}"
        );
        let e = err("[bridge]\nexport_streams = [\"pictures\"]\n");
        assert!(
            e.contains("b.toml") && e.contains("bridge.export_streams") && e.contains("pictures"),
            "{e}"
        );
        let e = err("[zenoh]\nkey_prefix = \"/x/\"\n[bridge]\nexport_streams = [\"features\"]\n");
        assert!(e.contains("zenoh.key_prefix"), "{e}");
        let e =
            err("[zenoh]\nconnect = [\"10.0.0.1\"]\n[bridge]\nexport_streams = [\"features\"]\n");
        assert!(e.contains("zenoh.connect[0]"), "{e}");
        let e = err("[zenoh]\nmode = \"router\"\n[bridge]\nexport_streams = [\"features\"]\n");
        assert!(e.contains("zenoh.mode"), "{e}");
        let e = err("[bridge]\nspeed = 3\n");
        assert!(e.contains("speed"), "{e}");
    }

    #[test]
    fn a_stream_both_ways_or_twice_is_refused() {
        let e = err("[bridge]\nexport_streams = [\"status\"]\nimport_streams = [\"status\"]\n");
        assert!(
            e.contains("bridge.import_streams") && e.contains("echo"),
            "{e}"
        );
        let e = err("[bridge]\nexport_streams = [\"status\", \"status\"]\n");
        assert!(e.contains("twice"), "{e}");
        let e = err("[bridge]\nexport_services = [\"control\"]\nimport_services = [\"control\"]\n");
        assert!(e.contains("bridge.import_services"), "{e}");
        let e = err("");
        assert!(e.contains("nothing to bridge"), "{e}");
    }

    #[test]
    fn the_commented_toml_reads_back() {
        let mut c = BridgeConfig::from_toml(OK, "b.toml").unwrap();
        c.import_services = vec![Rpc::Control, Rpc::Report];
        c.status_file = Some("/tmp/s.json".into());
        let back = BridgeConfig::from_toml(&c.to_toml(), "printed").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn the_example_configs_validate() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
        for f in ["bridge-plant.toml", "bridge-daemon.toml"] {
            BridgeConfig::from_file(&root.join(f), &IpcOverrides::default())
                .unwrap_or_else(|e| panic!("{f}: {e}"));
        }
    }

    /// Every key of the raw document is documented in config/README.md.
    #[test]
    fn every_key_is_documented() {
        let readme = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/README.md"),
        )
        .unwrap();
        let section = readme
            .split("## handeye-bridge")
            .nth(1)
            .expect("a handeye-bridge section in config/README.md");
        let v = toml::Value::try_from(RawBridgeConfig::default()).unwrap();
        for (table, keys) in v.as_table().unwrap() {
            for key in keys.as_table().unwrap().keys() {
                let dotted = format!("`{table}.{key}`");
                assert!(section.contains(&dotted), "{dotted} is not documented");
            }
        }
    }
}
