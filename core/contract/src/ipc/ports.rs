//! The IPC plumbing of the contract: where the processes meet ([`IpcSettings`]), the QoS every
//! opener uses ([`qos`]), the service openers, and latest-value reading ([`take_newest`]). The
//! payload types and service names are in the sibling modules, re-exported by the parent.

use super::*;

/// Where the processes meet: the service-name prefix and the iceoryx2 instance.
#[derive(Debug, Clone, PartialEq)]
pub struct IpcSettings {
    /// Prefix of every service name, e.g. `handeye/`.
    pub service_prefix: String,
    /// iceoryx2 `global.prefix` (file-name prefix of its resources).
    pub iceoryx2_prefix: String,
    /// iceoryx2 root directory; empty for iceoryx2's default (`/tmp/iceoryx2/`).
    pub iceoryx2_root: String,
}

impl Default for IpcSettings {
    fn default() -> Self {
        Self {
            service_prefix: "handeye/".into(),
            iceoryx2_prefix: "iox2_".into(),
            iceoryx2_root: String::new(),
        }
    }
}

/// Errors while setting up IPC. Each keeps iceoryx2's own error as its source, so that a
/// binary printing the chain (`{:#}` with anyhow) shows what iceoryx2 said.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A configured name is not acceptable to iceoryx2.
    #[error("invalid iceoryx2 name {value:?} for {what}")]
    InvalidName {
        /// Which setting.
        what: &'static str,
        /// Offending value.
        value: String,
        /// iceoryx2's reason.
        #[source]
        source: NameError,
    },
    /// iceoryx2 refused to create the node.
    #[error("cannot create iceoryx2 node")]
    Node(#[source] iceoryx2::node::NodeCreationFailure),
    /// iceoryx2 refused to create or open a service.
    #[error("cannot open service {service:?}")]
    Service {
        /// Full service name.
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: ServiceError,
    },
}

/// iceoryx2's reason for refusing a name (the source of [`IpcError::InvalidName`]).
#[derive(Debug, thiserror::Error)]
pub enum NameError {
    /// A file, path or node name.
    #[error(transparent)]
    Semantic(#[from] SemanticStringError),
    /// A service name.
    #[error(transparent)]
    Service(#[from] iceoryx2::service::service_name::ServiceNameError),
}

/// iceoryx2's reason for refusing to open or create a service (the source of
/// [`IpcError::Service`]), one variant per kind of service the contract opens.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A publish-subscribe service (open or create).
    #[error(transparent)]
    PublishSubscribe(
        #[from] iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError,
    ),
    /// A request-response service (open or create).
    #[error(transparent)]
    RequestResponse(
        #[from] iceoryx2::service::builder::request_response::RequestResponseOpenOrCreateError,
    ),
    /// A request-response service that must exist (open only).
    #[error(transparent)]
    RequestResponseOpen(
        #[from] iceoryx2::service::builder::request_response::RequestResponseOpenError,
    ),
    /// An event service (open or create).
    #[error(transparent)]
    Event(#[from] iceoryx2::service::builder::event::EventOpenOrCreateError),
}

impl IpcSettings {
    /// Full service name for `suffix`.
    pub fn service_name(&self, suffix: &str) -> String {
        format!("{}{}", self.service_prefix, suffix)
    }

    /// The iceoryx2 config for this instance.
    pub fn iceoryx2_config(&self) -> Result<iceoryx2::config::Config, IpcError> {
        let mut cfg = iceoryx2::config::Config::default();
        cfg.global.prefix =
            self.iceoryx2_prefix
                .as_str()
                .try_into()
                .map_err(|e: SemanticStringError| IpcError::InvalidName {
                    what: "ipc.iceoryx2_prefix",
                    value: self.iceoryx2_prefix.clone(),
                    source: e.into(),
                })?;
        if !self.iceoryx2_root.is_empty() {
            let mut root = self.iceoryx2_root.clone();
            if !root.ends_with('/') {
                root.push('/');
            }
            let path: iceoryx2::prelude::Path =
                root.as_str().try_into().map_err(|e: SemanticStringError| {
                    IpcError::InvalidName {
                        what: "ipc.iceoryx2_root",
                        value: self.iceoryx2_root.clone(),
                        source: e.into(),
                    }
                })?;
            cfg.global.set_root_path(&path);
        }
        Ok(cfg)
    }

    /// Creates an `ipc::Service` node for this instance with signal handling left to the caller.
    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, IpcError> {
        let cfg = self.iceoryx2_config()?;
        let node_name: NodeName =
            name.try_into()
                .map_err(|e: SemanticStringError| IpcError::InvalidName {
                    what: "node name",
                    value: name.into(),
                    source: e.into(),
                })?;
        NodeBuilder::new()
            .config(&cfg)
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(IpcError::Node)
    }

    /// Parses the full name of service `suffix`.
    pub fn iox_service_name(&self, suffix: &str) -> Result<ServiceName, IpcError> {
        let full = self.service_name(suffix);
        full.as_str()
            .try_into()
            .map_err(
                |e: iceoryx2::service::service_name::ServiceNameError| IpcError::InvalidName {
                    what: "ipc.service_prefix",
                    value: full.clone(),
                    source: e.into(),
                },
            )
    }
}

/// Publish-subscribe settings shared by every process, so that whoever opens first creates the
/// service with the same properties: safe overflow (a publisher never blocks), newest-sample
/// buffers and room for observers.
pub mod qos {
    /// Subscriber buffer of the daemon and the plant on latest-value streams (features,
    /// commands, ground truth, status): they only use the newest sample.
    pub const LATEST_BUFFER: usize = 4;
    /// Largest subscriber buffer a latest-value stream offers (the service's
    /// `subscriber_max_buffer_size`), for observers and recorders that must not lose samples
    /// between two polls.
    pub const STREAM_MAX_BUFFER: usize = 64;
    /// Subscriber buffer of observers and recorders.
    pub const OBSERVER_BUFFER: usize = 64;
    /// Subscriber buffer for the sample stream (must not lose samples at the collect rate).
    pub const SAMPLE_BUFFER: usize = 1024;
    /// Maximum subscribers per stream (daemon, recorder, observers, tests).
    pub const MAX_SUBSCRIBERS: usize = 16;
    /// Maximum publishers per stream (one owner plus one being restarted).
    pub const MAX_PUBLISHERS: usize = 4;
    /// Maximum nodes per service.
    pub const MAX_NODES: usize = 32;
    /// Maximum concurrent clients on the control service.
    pub const MAX_CLIENTS: usize = 16;
    /// Maximum concurrent clients on the report service (its responses are large).
    pub const MAX_REPORT_CLIENTS: usize = 4;
    /// Maximum subscribers on the sample stream (one collector and one being restarted).
    pub const MAX_SAMPLE_SUBSCRIBERS: usize = 2;
    /// Subscriber buffer for the plant-latency stream (one sample per plant interval).
    pub const LATENCY_BUFFER: usize = 2;
    /// Maximum subscribers on the plant-latency stream (its samples are large).
    pub const MAX_LATENCY_SUBSCRIBERS: usize = 4;
    /// Maximum notifiers on the frame event (one plant plus a restarted one).
    pub const MAX_NOTIFIERS: usize = 4;
    /// Maximum listeners on the frame event.
    pub const MAX_LISTENERS: usize = 16;
}

/// Opens (or creates) a publish-subscribe service with the contract's QoS. `buffer` is the
/// largest subscriber buffer the caller needs; latest-value streams always offer at least
/// [`qos::STREAM_MAX_BUFFER`], so that every opener asks for the same service.
pub fn open_stream<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    settings: &IpcSettings,
    suffix: &str,
    buffer: usize,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    IpcError,
> {
    let name = settings.iox_service_name(suffix)?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(buffer.max(qos::STREAM_MAX_BUFFER))
        .history_size(0)
        .max_subscribers(qos::MAX_SUBSCRIBERS)
        .max_publishers(qos::MAX_PUBLISHERS)
        .max_nodes(qos::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            service: settings.service_name(suffix),
            source: e.into(),
        })
}

/// Opens (or creates) the control request-response service.
pub fn open_control(
    node: &Node<ipc::Service>,
    settings: &IpcSettings,
) -> Result<
    iceoryx2::service::port_factory::request_response::PortFactory<
        ipc::Service,
        Request,
        (),
        Response,
        (),
    >,
    IpcError,
> {
    let name = settings.iox_service_name(service::CONTROL)?;
    node.service_builder(&name)
        .request_response::<Request, Response>()
        .max_clients(qos::MAX_CLIENTS)
        .max_nodes(qos::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            service: settings.service_name(service::CONTROL),
            source: e.into(),
        })
}

/// Opens (or creates) the training-sample stream ([`service::SAMPLES`]): the QoS of
/// [`open_stream`] with a [`qos::SAMPLE_BUFFER`]-deep buffer but only
/// [`qos::MAX_SAMPLE_SUBSCRIBERS`] subscribers (one collector, plus one restarted while the
/// dead one is cleaned up), since the publisher's segment, locked in the daemon's memory, grows
/// with subscribers × buffer.
pub fn open_sample_stream(
    node: &Node<ipc::Service>,
    settings: &IpcSettings,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        TrainingSample,
        (),
    >,
    IpcError,
> {
    let name = settings.iox_service_name(service::SAMPLES)?;
    node.service_builder(&name)
        .publish_subscribe::<TrainingSample>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(qos::SAMPLE_BUFFER)
        .history_size(0)
        .max_subscribers(qos::MAX_SAMPLE_SUBSCRIBERS)
        .max_publishers(qos::MAX_PUBLISHERS)
        .max_nodes(qos::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            service: settings.service_name(service::SAMPLES),
            source: e.into(),
        })
}

/// Opens (or creates) the plant-latency stream ([`service::PLANT_LATENCY`]): the QoS of
/// [`open_stream`] but fewer subscribers and a buffer of [`qos::LATENCY_BUFFER`], since each
/// sample is 16 KiB.
pub fn open_latency_stream(
    node: &Node<ipc::Service>,
    settings: &IpcSettings,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, PlantLatency, ()>,
    IpcError,
> {
    let name = settings.iox_service_name(service::PLANT_LATENCY)?;
    node.service_builder(&name)
        .publish_subscribe::<PlantLatency>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(qos::LATENCY_BUFFER)
        .history_size(0)
        .max_subscribers(qos::MAX_LATENCY_SUBSCRIBERS)
        .max_publishers(qos::MAX_PUBLISHERS)
        .max_nodes(qos::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            service: settings.service_name(service::PLANT_LATENCY),
            source: e.into(),
        })
}

/// Opens (or creates) the frame event service ([`service::FRAME_EVENT`]).
pub fn open_frame_event(
    node: &Node<ipc::Service>,
    settings: &IpcSettings,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
    let name = settings.iox_service_name(service::FRAME_EVENT)?;
    node.service_builder(&name)
        .event()
        .max_notifiers(qos::MAX_NOTIFIERS)
        .max_listeners(qos::MAX_LISTENERS)
        .max_nodes(qos::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            service: settings.service_name(service::FRAME_EVENT),
            source: e.into(),
        })
}

/// The report request-response service's port factory.
pub type ReportService = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    ReportRequest,
    (),
    ReportResponse,
    (),
>;

/// Opens the report service ([`service::REPORT`]); `create` = the daemon (open or create), else
/// a client (open only, so a missing daemon is an error, not a wait).
pub fn open_report(
    node: &Node<ipc::Service>,
    settings: &IpcSettings,
    create: bool,
) -> Result<ReportService, IpcError> {
    let name = settings.iox_service_name(service::REPORT)?;
    let b = node
        .service_builder(&name)
        .request_response::<ReportRequest, ReportResponse>()
        .max_clients(qos::MAX_REPORT_CLIENTS)
        .max_active_requests_per_client(1)
        .max_response_buffer_size(1)
        .max_nodes(qos::MAX_NODES);
    let r = if create {
        b.open_or_create().map_err(ServiceError::from)
    } else {
        b.open().map_err(ServiceError::from)
    };
    r.map_err(|source| IpcError::Service {
        service: settings.service_name(service::REPORT),
        source,
    })
}

/// Receives every queued sample and returns the newest (latest-value semantics).
pub fn take_newest<T: core::fmt::Debug + ZeroCopySend + Copy>(
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
) -> Option<T> {
    let mut newest = None;
    while let Ok(Some(sample)) = sub.receive() {
        newest = Some(*sample);
    }
    newest
}
