//! The ROS 2 edge of wheelrail: the `[node]` schema of the config ([`config`]), message types
//! mirroring `msg/` ([`msgs`]), input validation ([`commands`]), chunk-to-message conversion
//! ([`outputs`]), `--ros-args` ([`args`]), the declared parameters ([`parameters`]) and the
//! node itself ([`node`]). Only [`node`] talks to the network.

pub mod args;
pub mod cdr;
pub mod commands;
pub mod config;
pub mod msgs;
pub mod node;
pub mod outputs;
pub mod parameters;
