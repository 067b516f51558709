//! A guard against operator files truncated while mapped (issue 12). Reading a page of a
//! mapping past the end of its (now shorter) file raises SIGBUS, which would kill the process:
//! a run, or the whole job service with every job in it. Mapped ranges are registered here; a
//! SIGBUS inside one puts a zero page over the faulting page (so the read completes) and marks
//! the range hit. The reader then fails its job (`MappedF64::damaged`, and the file identity
//! check of `OperatorFile::unchanged`); nothing else is affected. A SIGBUS outside every
//! registered range gets the default action, as before.
//!
//! Why this and not the alternatives: copying each file into memory on open loses what the
//! store is for (stacks shared between runs through the page cache, gigabytes not duplicated
//! per job); file leases need the file's owner or CAP_LEASE and break on NFS; read-only modes
//! do not stop root or `truncate` by the owner. The guard costs nothing while no file changes.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Mapped ranges watched at once (operator files open in one process, 4 stacks each).
const SLOTS: usize = 256;

static START: [AtomicUsize; SLOTS] = [const { AtomicUsize::new(0) }; SLOTS];
static LEN: [AtomicUsize; SLOTS] = [const { AtomicUsize::new(0) }; SLOTS];
static HIT: [AtomicBool; SLOTS] = [const { AtomicBool::new(false) }; SLOTS];
static PAGE: AtomicUsize = AtomicUsize::new(4096);
static INSTALL: Once = Once::new();

/// A registered range; unregistered on drop.
#[derive(Debug)]
pub(crate) struct Guard {
    slot: Option<usize>,
}

impl Guard {
    /// Watches `len` bytes at `start` (the whole mapping). With every slot taken the range is
    /// not watched (a SIGBUS there is fatal, as without the guard).
    pub(crate) fn watch(start: *const u8, len: usize) -> Self {
        INSTALL.call_once(install);
        if len == 0 {
            return Self { slot: None };
        }
        for slot in 0..SLOTS {
            if LEN[slot].compare_exchange(0, usize::MAX, Ordering::AcqRel, Ordering::Relaxed).is_ok() {
                HIT[slot].store(false, Ordering::Relaxed);
                START[slot].store(start as usize, Ordering::Release);
                LEN[slot].store(len, Ordering::Release);
                return Self { slot: Some(slot) };
            }
        }
        Self { slot: None }
    }

    /// Whether a read in the range faulted (the file shrank under it).
    pub(crate) fn hit(&self) -> bool {
        self.slot.is_some_and(|s| HIT[s].load(Ordering::Acquire))
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(s) = self.slot {
            START[s].store(0, Ordering::Release);
            LEN[s].store(0, Ordering::Release);
        }
    }
}

fn install() {
    // SAFETY: sysconf and sigaction with a handler that only does async-signal-safe work
    // (atomics, mmap, sigaction).
    unsafe {
        let page = libc::sysconf(libc::_SC_PAGESIZE);
        if page > 0 {
            PAGE.store(page as usize, Ordering::Relaxed);
        }
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = handler as *const () as usize;
        action.sa_flags = libc::SA_SIGINFO;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGBUS, &action, std::ptr::null_mut());
    }
}

extern "C" fn handler(_sig: libc::c_int, info: *mut libc::siginfo_t, _ctx: *mut libc::c_void) {
    // SAFETY: the kernel passes a valid siginfo for SA_SIGINFO handlers.
    let addr = unsafe { (*info).si_addr() } as usize;
    for slot in 0..SLOTS {
        let (start, len) = (START[slot].load(Ordering::Acquire), LEN[slot].load(Ordering::Acquire));
        if len != 0 && len != usize::MAX && addr >= start && addr - start < len {
            let page = PAGE.load(Ordering::Relaxed);
            let at = addr & !(page - 1);
            // SAFETY: replaces one page of our own read-only mapping with a zero page.
            let done = unsafe {
                libc::mmap(
                    at as *mut libc::c_void,
                    page,
                    libc::PROT_READ,
                    libc::MAP_PRIVATE | libc::MAP_FIXED | libc::MAP_ANONYMOUS,
                    -1,
                    0,
                )
            };
            if done != libc::MAP_FAILED {
                HIT[slot].store(true, Ordering::Release);
                return;
            }
        }
    }
    // Not ours: the default action (the fault repeats and ends the process, as it would have).
    // SAFETY: resetting a signal's disposition is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGBUS, libc::SIG_DFL);
    }
}
