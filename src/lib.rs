//! wheelrail: wheel/rail vibration from out-of-round railway wheels.
//!
//! An elastic wheelset (Timoshenko axle with rigid bodies, symmetric modes) rolls on a
//! ballasted track (infinite Timoshenko rail on periodic discrete supports) through a
//! nonlinear Hertz contact; the wheel is polygonal, flat or measured, the rail rough or
//! defective. The equations are those of T. Mazilu et al., "Wheel/rail interaction due to the
//! polygonal wheel" (U.P.B. Scientific Bulletin, Series D; equation numbers in the docs refer
//! to it), solved in the time domain with the Green's matrix of the track (eqs 18-21).
//!
//! The layout follows the physics: [`wheelset`], [`track`], [`contact`], [`excitation`], and the
//! [`engine`] that puts them together; [`analysis`] reads the results. None of these modules
//! does I/O; the CLI, the recorder ([`record`]) and the ROS 2 node ([`ros`]) live at the edge.
//! [`sensor`] is the virtual axle-box accelerometer (anti-alias decimation, sensor model).
//! [`cli`] is the command-line front end (flags, files, printing, figures; `anyhow` errors),
//! shared by the `wheelrail` binary and the Python module, so both parse and refuse alike.

// The front end names the library by its crate name, as the binary and the Python module do.
extern crate self as wheelrail;

pub mod analysis;
pub mod banded;
pub mod cli;
pub mod config;
pub mod contact;
pub mod engine;
pub mod excitation;
pub mod kernel;
pub mod plot;
pub mod range;
pub mod record;
pub mod ros;
pub mod sensor;
pub mod timoshenko;
pub mod track;
pub mod wheelset;
mod wrap;
