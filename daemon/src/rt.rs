//! Real-time set-up of the daemon, done once before the servo loop starts: locked memory,
//! `/dev/cpu_dma_latency` held at 0 (process-wide), the servo thread pinned to its CPU under
//! SCHED_FIFO with a prefaulted stack, and the daemon's other threads kept off that CPU.
//!
//! Each measure is configured in `[rt]`. When the system does not permit one, the daemon says so
//! with one warning on stderr and runs without it; what is in force is reported in
//! `Status::rt_flags`, `rt_priority` and `rt_cpu`.

use handeye_config::daemon::RtParams;
use handeye_contract::ipc::rt_flags;
use std::fs::File;
use std::io::Write;

/// Linux capability numbers (linux/capability.h).
const CAP_IPC_LOCK: u32 = 14;

/// One warning line on stderr.
pub fn warn(msg: &str) {
    eprintln!("handeyed: warning: {msg}");
}

/// True when this process holds capability `cap` in its effective set (from /proc/self/status).
fn has_capability(cap: u32) -> bool {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return false;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        .is_some_and(|bits| bits & (1u64 << cap) != 0)
}

/// The process-wide measures in force; keep it alive for the daemon's life (it holds the
/// `/dev/cpu_dma_latency` file open).
pub struct ProcessRt {
    /// [`rt_flags::MEMORY_LOCKED`] and [`rt_flags::DMA_LATENCY`] bits.
    pub flags: u32,
    /// `rt.retain_heap` is in force (no contract bit: reported in the start-up log).
    pub heap_retained: bool,
    _dma_latency: Option<File>,
}

/// Makes glibc's malloc keep every freed byte in the process: no trimming of the heap top or of
/// a thread's arena (`M_TRIM_THRESHOLD` -1: `brk` shrink and `madvise(MADV_DONTNEED)`), and no
/// allocation served by its own `mmap` (`M_MMAP_MAX` 0), whose `free` would be a `munmap`. Each
/// of those returns pages to the kernel, which flushes them from the TLB of every CPU that has
/// run one of the process's threads: the servo CPU receives a TLB-shootdown interrupt for work
/// done by the control and reporting threads (docs/performance.md, "Where late wake-ups come
/// from"). Call once, before the other threads start.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn retain_heap() -> Result<(), String> {
    // libc: rustix has no mallopt (a glibc function, not a system call).
    // SAFETY: mallopt only sets allocator parameters, under malloc's own lock.
    let trim = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, -1) };
    // SAFETY: as above.
    let mmap = unsafe { libc::mallopt(libc::M_MMAP_MAX, 0) };
    if trim == 1 && mmap == 1 {
        Ok(())
    } else {
        Err(format!(
            "rt.retain_heap: mallopt refused (M_TRIM_THRESHOLD: {trim}, M_MMAP_MAX: {mmap}); \
             freed heap memory may be returned to the kernel"
        ))
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn retain_heap() -> Result<(), String> {
    Err("rt.retain_heap: only implemented for glibc (mallopt); not applied".to_string())
}

fn lock_memory() -> Result<(), String> {
    let lim = rustix::process::getrlimit(rustix::process::Resource::Memlock);
    if let Some(cur) = lim.current {
        if !has_capability(CAP_IPC_LOCK) {
            return Err(format!(
                "rt.lock_memory: memory not locked: RLIMIT_MEMLOCK is {} KiB and CAP_IPC_LOCK is \
                 not held, and locking all future memory under a finite limit would make later \
                 allocations fail (set LimitMEMLOCK=infinity or grant CAP_IPC_LOCK)",
                cur / 1024
            ));
        }
    }
    use rustix::mm::MlockAllFlags;
    rustix::mm::mlockall(MlockAllFlags::CURRENT | MlockAllFlags::FUTURE).map_err(|e| {
        format!(
            "rt.lock_memory: mlockall(MCL_CURRENT | MCL_FUTURE) failed: {}; memory not locked",
            std::io::Error::from(e)
        )
    })
}

fn hold_dma_latency() -> Result<File, String> {
    let path = "/dev/cpu_dma_latency";
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(|e| format!("rt.cpu_dma_latency: cannot open {path}: {e}; not held"))?;
    f.write_all(&0i32.to_ne_bytes())
        .map_err(|e| format!("rt.cpu_dma_latency: cannot write 0 to {path}: {e}; not held"))?;
    Ok(f)
}

/// Locks memory, keeps the heap and holds the DMA latency at 0, as configured; call before any
/// thread starts.
pub fn setup_process(p: &RtParams) -> ProcessRt {
    let mut flags = 0;
    if p.lock_memory {
        match lock_memory() {
            Ok(()) => flags |= rt_flags::MEMORY_LOCKED,
            Err(why) => warn(&why),
        }
    }
    let heap_retained = p.retain_heap
        && match retain_heap() {
            Ok(()) => true,
            Err(why) => {
                warn(&why);
                false
            }
        };
    let dma = if p.cpu_dma_latency {
        match hold_dma_latency() {
            Ok(f) => {
                flags |= rt_flags::DMA_LATENCY;
                Some(f)
            }
            Err(why) => {
                warn(&why);
                None
            }
        }
    } else {
        None
    };
    ProcessRt {
        flags,
        heap_retained,
        _dma_latency: dma,
    }
}

/// Restricts the calling thread (and the threads it spawns later, which inherit its mask) to
/// the allowed CPUs other than the servo CPU. Does nothing without pinning or without another
/// CPU.
pub fn keep_off_servo_cpu(p: &RtParams) {
    let Some(servo) = p.cpu else {
        return;
    };
    let others: Vec<usize> = allowed_cpus()
        .into_iter()
        .filter(|&id| id != servo)
        .collect();
    if others.is_empty() {
        warn(&format!(
            "rt.cpu {servo}: no other CPU is allowed to this process; the daemon's other threads \
             share CPU {servo} with the servo thread"
        ));
        return;
    }
    if let Err(e) = set_affinity(&others) {
        warn(&format!(
            "rt.cpu {servo}: cannot move the other threads off CPU {servo}: {e}"
        ));
    }
}

/// The CPUs the calling thread may run on (empty if the kernel does not say): core_affinity's
/// list, which on Linux is the calling thread's affinity mask.
fn allowed_cpus() -> Vec<usize> {
    core_affinity::get_core_ids()
        .unwrap_or_default()
        .into_iter()
        .map(|c| c.id)
        .collect()
}

/// Restricts the calling thread to `cpus` (each below `CpuSet::MAX_CPU`, as every CPU index the
/// config accepts is). rustix, not core_affinity, whose `set_for_current` pins to one CPU and
/// reports only true or false: this takes a set and returns the kernel's reason.
fn set_affinity(cpus: &[usize]) -> std::io::Result<()> {
    let mut set = rustix::thread::CpuSet::new();
    for &id in cpus {
        if id >= rustix::thread::CpuSet::MAX_CPU {
            return Err(std::io::Error::from(rustix::io::Errno::INVAL));
        }
        set.set(id);
    }
    Ok(rustix::thread::sched_setaffinity(None, &set)?)
}

/// The servo thread's measures in force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ThreadRt {
    /// [`rt_flags::FIFO`] and [`rt_flags::PINNED`] bits.
    pub flags: u32,
    /// SCHED_FIFO priority in force (0: SCHED_OTHER).
    pub priority: u32,
    /// CPU pinned to (-1: none).
    pub cpu: i32,
}

/// Touches `bytes` of stack below the caller so that the loop never faults a stack page in.
#[inline(never)]
fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    #[inline(never)]
    fn touch(n: usize) {
        let mut buf = [0u8; CHUNK];
        for i in (0..CHUNK).step_by(4096) {
            // SAFETY: i < CHUNK, inside buf.
            unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
        }
        std::hint::black_box(&buf);
        if n > 1 {
            touch(n - 1);
        }
    }
    if bytes > 0 {
        touch(bytes.div_ceil(CHUNK));
    }
}

/// Stack size for the servo thread: room for the prefaulted part plus ordinary use. (With
/// locked memory every thread's whole stack is resident, so the threads get what they need
/// rather than the 2 MiB default.) Measured with memory unlocked (pages touched, from
/// /proc/PID/smaps, 2026-12-14): with the default 256 KiB prefault the thread had touched
/// 288 KiB of its stack in all, so everything beyond the prefault, set-up included, fits in
/// 32 KiB; 512 KiB is kept for rare paths (error formatting, a panic message).
pub fn servo_stack_size(p: &RtParams) -> usize {
    p.prefault_stack_bytes + 512 * 1024
}

/// Stack size for the reporting thread (iceoryx2 set-up, 17 KiB responses, serialization).
/// Measured as above: 232 KiB touched after serving summary and interval-log requests; 512 KiB
/// leaves more than twice that.
pub const REPORT_STACK: usize = 512 * 1024;

/// Stack size for the supervisor thread.
pub const SUPERVISOR_STACK: usize = 256 * 1024;

/// Pins the calling (servo) thread, raises it to SCHED_FIFO and prefaults its stack, as
/// configured; each refusal falls back with one warning.
pub fn setup_servo_thread(p: &RtParams) -> ThreadRt {
    let mut out = ThreadRt {
        flags: 0,
        priority: 0,
        cpu: -1,
    };
    if let Some(cpu) = p.cpu {
        match set_affinity(&[cpu]) {
            Ok(()) => {
                out.flags |= rt_flags::PINNED;
                out.cpu = cpu as i32;
            }
            Err(e) => warn(&format!(
                "rt.cpu {cpu}: cannot pin the servo thread to CPU {cpu} ({e}); it runs unpinned"
            )),
        }
    }
    if p.priority > 0 {
        // libc, not rustix: rustix has no wrapper of pthread_setschedparam or
        // sched_setscheduler (scheduling policies), so this one call stays hand-written.
        let param = libc::sched_param {
            sched_priority: p.priority as libc::c_int,
        };
        // SAFETY: valid sched_param for the calling thread.
        let r =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if r == 0 {
            out.flags |= rt_flags::FIFO;
            out.priority = p.priority;
        } else {
            warn(&format!(
                "rt.priority {}: SCHED_FIFO refused ({}); the servo thread runs SCHED_OTHER \
                 (grant CAP_SYS_NICE or raise RLIMIT_RTPRIO, e.g. LimitRTPRIO=)",
                p.priority,
                std::io::Error::from_raw_os_error(r)
            ));
        }
    }
    prefault_stack(p.prefault_stack_bytes);
    out
}

/// One line describing what is in force, for the start-up log.
pub fn describe(flags: u32, priority: u32, cpu: i32) -> String {
    let mut parts = Vec::new();
    parts.push(if flags & rt_flags::FIFO != 0 {
        format!("SCHED_FIFO {priority}")
    } else {
        "SCHED_OTHER".to_string()
    });
    parts.push(if flags & rt_flags::PINNED != 0 {
        format!("pinned to CPU {cpu}")
    } else {
        "not pinned".to_string()
    });
    parts.push(
        if flags & rt_flags::MEMORY_LOCKED != 0 {
            "memory locked"
        } else {
            "memory not locked"
        }
        .to_string(),
    );
    parts.push(
        if flags & rt_flags::DMA_LATENCY != 0 {
            "cpu_dma_latency 0 held"
        } else {
            "cpu_dma_latency not held"
        }
        .to_string(),
    );
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn page_size() -> usize {
        rustix::param::page_size()
    }

    /// Pages of `[lo, hi)` that are resident (mincore), and how many pages that is.
    fn resident(lo: usize, hi: usize) -> (usize, usize) {
        let page = page_size();
        let n = (hi - lo) / page;
        let mut vec = vec![0u8; n];
        // libc: rustix has no mincore.
        // SAFETY: [lo, hi) lies inside this thread's mapped stack; vec has one byte per page.
        let r = unsafe { libc::mincore(lo as *mut libc::c_void, hi - lo, vec.as_mut_ptr()) };
        assert_eq!(r, 0, "mincore: {}", std::io::Error::last_os_error());
        (vec.iter().filter(|&&b| b & 1 != 0).count(), n)
    }

    /// The pages below the caller's frame are not resident before `prefault_stack` and all are
    /// after it (stacks grow down on x86-64 and aarch64). The region is first dropped with
    /// MADV_DONTNEED and kept out of transparent huge pages, so that "not resident" holds
    /// before and the check cannot pass without the prefault.
    #[test]
    fn prefault_makes_the_stack_below_the_caller_resident() {
        const BYTES: usize = 512 * 1024;
        std::thread::Builder::new()
            .stack_size(2 * BYTES + 256 * 1024)
            .spawn(|| {
                let page = page_size();
                let marker = 0u8;
                let sp = std::hint::black_box(&marker) as *const u8 as usize;
                // From 64 KiB below this frame (room for the calls made here) to 32 KiB above
                // the prefault's end (its frames hold a little more than the bytes asked for).
                let hi = (sp - 64 * 1024) & !(page - 1);
                let lo = (hi - (BYTES - 96 * 1024)).next_multiple_of(page);
                // SAFETY: [lo, hi) is unused stack of this thread, below every live frame.
                unsafe {
                    use rustix::mm::{madvise, Advice};
                    let p = lo as *mut std::ffi::c_void;
                    madvise(p, hi - lo, Advice::LinuxNoHugepage).unwrap();
                    madvise(p, hi - lo, Advice::LinuxDontNeed).unwrap();
                }
                let (before, pages) = resident(lo, hi);
                assert_eq!(before, 0, "{before} of {pages} pages resident before");
                prefault_stack(0);
                assert_eq!(resident(lo, hi).0, 0, "prefault_stack(0) touched the stack");
                prefault_stack(BYTES);
                let (after, pages) = resident(lo, hi);
                assert_eq!(after, pages, "{after} of {pages} pages resident after");
            })
            .unwrap()
            .join()
            .unwrap();
    }

    #[test]
    fn disabled_measures_do_nothing_and_warn_nothing() {
        let p = RtParams {
            priority: 0,
            cpu: None,
            lock_memory: false,
            prefault_stack_bytes: 0,
            cpu_dma_latency: false,
            retain_heap: false,
        };
        let process = setup_process(&p);
        assert_eq!(process.flags, 0);
        assert!(!process.heap_retained);
        let t = std::thread::spawn(move || setup_servo_thread(&p))
            .join()
            .unwrap();
        assert_eq!(
            t,
            ThreadRt {
                flags: 0,
                priority: 0,
                cpu: -1
            }
        );
    }

    /// glibc serves an allocation above its largest mmap threshold (32 MiB on 64-bit) with its
    /// own mmap (counted in `mallinfo2().hblkhd`, the bytes in mmapped chunks), so its free
    /// would be a munmap; after `retain_heap` the same allocation comes from the heap.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn retain_heap_serves_large_allocations_from_the_heap() {
        const BYTES: usize = 48 << 20;
        // libc: mallinfo2 is glibc's; rustix has none.
        // SAFETY: mallinfo2 only reads the allocator's statistics.
        let mmapped = || unsafe { libc::mallinfo2() }.hblkhd;
        let base = mmapped();
        let v = std::hint::black_box(vec![1u8; BYTES]);
        let before = mmapped() - base;
        drop(v);
        retain_heap().unwrap();
        let base = mmapped();
        let v = std::hint::black_box(vec![1u8; BYTES]);
        let after = mmapped().saturating_sub(base);
        drop(v);
        assert!(
            before >= BYTES,
            "before retain_heap: {before} bytes mmapped for a {BYTES}-byte allocation"
        );
        assert_eq!(after, 0, "after retain_heap: {after} bytes mmapped");
    }

    #[test]
    fn describe_names_every_measure() {
        let all =
            rt_flags::FIFO | rt_flags::PINNED | rt_flags::MEMORY_LOCKED | rt_flags::DMA_LATENCY;
        assert_eq!(
            describe(all, 80, 1),
            "SCHED_FIFO 80, pinned to CPU 1, memory locked, cpu_dma_latency 0 held"
        );
        assert!(describe(0, 0, -1).starts_with("SCHED_OTHER, not pinned"));
    }
}
