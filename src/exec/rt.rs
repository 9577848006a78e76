//! The real-time knobs of a task thread: SCHED_FIFO priority, core affinity, locked memory and a
//! pre-faulted stack. Each says whether it worked; without privilege the executor runs anyway.

use std::sync::atomic::{AtomicBool, Ordering};

/// What a thread actually got.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RtStatus {
    pub fifo: bool,
    pub pinned: bool,
    pub memory_locked: bool,
}

impl RtStatus {
    pub fn realtime(&self) -> bool {
        self.fifo && self.pinned && self.memory_locked
    }
}

static WARNED: AtomicBool = AtomicBool::new(false);

/// Prints `msg` once per process: a deployment without privilege says so, clearly, one time.
pub fn warn_once(msg: &str) {
    if !WARNED.swap(true, Ordering::Relaxed) {
        eprintln!("skybus: warning: {msg}; running without real-time guarantees (report: \"realtime\": false)");
    }
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault on a hot path after start-up.
pub fn lock_memory() -> Result<(), std::io::Error> {
    // SAFETY: plain syscall.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// SCHED_FIFO at `priority` for the calling thread.
pub fn set_fifo(priority: i32) -> Result<(), std::io::Error> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: valid param; 0 = calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Back to SCHED_OTHER: a task thread's teardown (dropping its iceoryx2 ports unmaps segments and
/// removes files, about a millisecond) must not run at real-time priority over a peer's release.
pub fn set_normal() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscall on the calling thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}

/// Pins the calling thread to CPU `core`.
pub fn pin_to_core(core: usize) -> bool {
    core_affinity::set_for_current(core_affinity::CoreId { id: core })
}

/// Touches `bytes` of stack so the release loop never takes a stack page fault.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(remaining: usize) {
        let mut buf = [0u8; CHUNK];
        // SAFETY: writing our own local buffer; volatile so it is not optimised away.
        unsafe { core::ptr::write_volatile(buf.as_mut_ptr(), 1) };
        if remaining > CHUNK {
            touch(remaining - CHUNK);
        }
        core::hint::black_box(&buf);
    }
    touch(bytes);
}

/// Busy threads at SCHED_IDLE, one per core, until dropped: see `ExecSettings::keep_awake`.
pub struct KeepAwake {
    stop: std::sync::Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl KeepAwake {
    pub fn start(cores: &[usize]) -> Self {
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let threads = cores
            .iter()
            .map(|&core| {
                let stop = stop.clone();
                std::thread::Builder::new()
                    .name(format!("keep-awake-{core}"))
                    .spawn(move || {
                        pin_to_core(core);
                        let param = libc::sched_param { sched_priority: 0 };
                        // SAFETY: plain syscall on the calling thread.
                        unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
                        while !stop.load(Ordering::Relaxed) {
                            for _ in 0..1000 {
                                core::hint::spin_loop();
                            }
                        }
                    })
                    .expect("spawn keep-awake thread")
            })
            .collect();
        Self { stop, threads }
    }
}

impl Drop for KeepAwake {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
