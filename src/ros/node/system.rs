//! What the node asks of the operating system: CPU time, resident memory, the ROS 2
//! environment variables, the allocator's tuning, the clock and the stop signals.

use super::NodeError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

/// CPU time of this process so far (user + system, all threads) [s].
pub(super) fn process_cpu_time() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a rusage struct into the pointer it is given.
    let usage = unsafe {
        libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr());
        usage.assume_init()
    };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

/// Resident set size of this process [bytes] (0 where /proc is not available).
pub fn resident_memory() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |pages| {
            // SAFETY: sysconf only reads a system constant.
            pages * unsafe { libc::sysconf(libc::_SC_PAGESIZE) }.max(1) as u64
        })
}

/// `ROS_DOMAIN_ID` (0 when unset), checked.
pub fn domain_id_from_env() -> Result<u16, crate::config::ConfigError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => match s.trim().parse::<u16>() {
            Ok(id) if id <= 232 => Ok(id),
            _ => Err(crate::config::ConfigError::OutOfRange {
                key: "ROS_DOMAIN_ID (environment)".into(),
                value: s,
                range: "[0, 232]".into(),
            }),
        },
    }
}

/// True when the environment asks ROS 2 to stay on this host.
pub fn localhost_from_env() -> bool {
    std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .is_ok_and(|v| v.eq_ignore_ascii_case("LOCALHOST"))
        || std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v == "1")
}

/// glibc raises its mmap threshold each time a large block is freed, after which chunk-sized
/// buffers (signals, MCAP chunks, DDS samples) come from the heap arenas of three threads and
/// stay resident: measured 168 MB peak instead of 146 MB over 300 s as fast as possible. A
/// fixed 128 KiB threshold keeps large blocks in mmap, returned to the system when freed.
pub(super) fn keep_freed_memory_returnable() {
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt only changes allocator tuning parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

pub(super) fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Stops the loop on SIGINT or SIGTERM.
pub(super) fn stop_on_signals() -> Result<Arc<AtomicBool>, NodeError> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    let mut int = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt())?;
    tokio::spawn(async move {
        tokio::select! {
            _ = term.recv() => {},
            _ = int.recv() => {},
        }
        flag.store(true, Ordering::SeqCst);
    });
    Ok(stop)
}
