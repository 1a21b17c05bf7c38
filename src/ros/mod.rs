//! The ROS 2 edge of wheelrail: message types mirroring `msg/` ([`msgs`]), input validation
//! ([`commands`]), chunk-to-message conversion ([`outputs`]) and the node itself ([`node`]).
//! Only [`node`] talks to the network.

pub mod args;
pub mod commands;
pub mod msgs;
pub mod node;
pub mod outputs;
pub mod parameters;
