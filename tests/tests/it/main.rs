//! The integration-test binary: real `sim-plant` and `handeyed` processes over real iceoryx2
//! shared memory, one module per topic. Each test owns a unique service prefix and iceoryx2 root.

mod adaptive;
mod bridge;
mod cli;
mod collect_train;
mod faults;
mod faults_loop;
mod hand_state;
mod layering;
mod pixels;
mod plant_guide;
mod python_plant;
mod realtime;
mod record_replay;
mod scenarios;
mod security;
mod systemd;
mod tracking;
mod training_range;
