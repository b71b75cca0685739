//! Snapshot storage straight from the system's zeroed pages.
//!
//! The adjoint's snapshots of a long run take tens of megabytes (2000 states of N = 1024 are
//! 33 MB), written once by the forward sweep and read once, backwards, by the reverse sweep.
//! Two costs come with such a buffer besides the traffic itself (docs/performance.md, "the
//! snapshot buffer", measured with `cargo run --release -p tg1d-benches --bin split`):
//! - zeroing it first: Rust's `alloc_zeroed` for 32-byte alignment is `malloc` + `memset`
//!   (glibc's `calloc` only serves the default alignment), a pass over every page before use;
//! - a page fault and a TLB entry per 4 KiB page, 8 000 of them.
//!
//! [`PageBuf`] maps anonymous memory (`mmap`: zero pages, nothing written until used) and asks
//! for transparent huge pages (`madvise(MADV_HUGEPAGE)`; this kernel's default is `madvise`):
//! one fault and one TLB entry per 2 MiB. Elsewhere than Linux, or when the mapping fails
//! (a strict overcommit policy, say), it falls back to an ordinary zeroed allocation; the
//! contents are the same either way, only the speed differs.
//!
//! Fresh pages still cost the kernel's zeroing (`clear_page_erms` in a profile of the tube's
//! gradient; docs/performance.md). An optimizer, or scipy calling `tg1d.gradient`, asks for one gradient
//! after another of the same size, so each thread keeps the snapshot buffer of its last
//! gradient, up to [`KEEP_BYTES`], for the next one ([`PageBuf::try_take`], [`PageBuf::give_back`]).
//! A reused buffer holds the states of an earlier run: the adjoint driver writes every slot
//! before it reads it (a schedule restores only what it stored), so results do not depend on
//! what was there (tested bitwise).

use crate::simd::AVec;
use std::cell::{Cell, RefCell};
use std::ops::{Deref, DerefMut};

/// The largest snapshot buffer a thread keeps for its next gradient (64 MiB: 4 000 states of
/// N = 1024); larger ones go back to the system when their gradient ends.
pub const KEEP_BYTES: usize = 64 << 20;

thread_local! {
    /// The spare snapshot buffer of this thread (see the module documentation).
    static SPARE: RefCell<Option<PageBuf>> = const { RefCell::new(None) };
}

/// `len` zeros in page-aligned memory of the system's (see the module documentation).
pub(crate) struct PageBuf {
    mem: Mem,
    len: usize,
    /// streaming stores issued since the last fence (see [`PageBuf::stream_from`])
    unfenced: Cell<bool>,
    /// straight from the system, never written (not a thread's spare)
    fresh: bool,
}

enum Mem {
    #[cfg(target_os = "linux")]
    Mapped {
        ptr: std::ptr::NonNull<f64>,
        bytes: usize,
    },
    Heap(AVec),
}

// SAFETY: `PageBuf` owns its mapping exclusively (like a `Vec`): no other handle to the memory
// exists, so moving it to another thread is as safe as for `Vec<f64>` (a thread switch orders
// streaming stores like any others).
unsafe impl Send for PageBuf {}

/// Buffers at least this large ask for huge pages (one huge page: smaller ones gain nothing).
#[cfg(target_os = "linux")]
const HUGE: usize = 2 << 20;

impl PageBuf {
    /// `len` zeros (aborts, as any Rust allocation, when the system refuses the memory: for
    /// small buffers; the snapshots use [`PageBuf::try_zeros`]).
    pub fn zeros(len: usize) -> PageBuf {
        match PageBuf::try_zeros(len) {
            Some(b) => b,
            None => PageBuf {
                mem: Mem::Heap(AVec::zeros(len)),
                len,
                unfenced: Cell::new(false),
                fresh: true,
            },
        }
    }

    /// `len` zeros, or None when the system refuses the memory (mapped pages, else the heap).
    pub fn try_zeros(len: usize) -> Option<PageBuf> {
        let buf = |mem| PageBuf {
            mem,
            len,
            unfenced: Cell::new(false),
            fresh: true,
        };
        #[cfg(target_os = "linux")]
        if len > 0 {
            if let Some(mem) = map_zeroed(len) {
                return Some(buf(mem));
            }
        }
        AVec::try_zeros(len).map(|v| buf(Mem::Heap(v)))
    }

    /// `self[at..at + src.len()] = src` with non-temporal (streaming) stores where the
    /// processor has them (x86-64: SSE2's `movntpd`, on every x86-64 processor): the lines go
    /// to memory without being read first and without taking cache space that the running
    /// sweep uses. For snapshot buffers far larger than the caches; for ones that fit, slower
    /// (the backward sweep then reads them from memory): see `adjoint::driver::STREAM_BYTES`.
    /// No fence per call: the next read or write through `Deref` fences first.
    ///
    /// A plain copy when `at` or `src` is not 16-byte aligned or `src` is of odd length (state
    /// slots and working states are 32-byte aligned, their lengths multiples of 8).
    pub fn stream_from(&mut self, at: usize, src: &[f64]) {
        assert!(at + src.len() <= self.len, "stream_from: out of bounds");
        #[cfg(target_arch = "x86_64")]
        {
            let dst = self.raw_ptr().wrapping_add(at);
            if src.as_ptr() as usize % 16 == 0 && dst as usize % 16 == 0 && src.len() % 2 == 0 {
                use std::arch::x86_64::{_mm_load_pd, _mm_stream_pd};
                // SAFETY: SSE2 is part of x86-64; [at, at + len) is inside the buffer (checked
                // above), both pointers are 16-byte aligned (checked) and each access
                // [i, i + 2) is inside both (i + 2 <= len, len even); `&mut self` excludes any
                // other access meanwhile, and `unfenced` makes the next one fence.
                unsafe {
                    for i in (0..src.len()).step_by(2) {
                        _mm_stream_pd(dst.add(i), _mm_load_pd(src.as_ptr().add(i)));
                    }
                }
                self.unfenced.set(true);
                return;
            }
        }
        self[at..at + src.len()].copy_from_slice(src);
    }

    /// The start of the memory (no fence, no reference made).
    fn raw_ptr(&mut self) -> *mut f64 {
        match &mut self.mem {
            #[cfg(target_os = "linux")]
            Mem::Mapped { ptr, .. } => ptr.as_ptr(),
            Mem::Heap(v) => v.as_mut_ptr(),
        }
    }

    /// Order the streaming stores before any later access (`sfence`), if any were issued.
    #[inline]
    fn fence(&self) {
        if self.unfenced.get() {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `sfence` has no operands and no precondition (SSE, part of x86-64).
            unsafe {
                std::arch::x86_64::_mm_sfence();
            }
            self.unfenced.set(false);
        }
    }

    /// `len` entries, contents unspecified: the thread's spare buffer when it has exactly this
    /// size (an optimizer's gradients all do), fresh zeroed pages otherwise (the spare is then
    /// released: a larger one would hold more memory than the run accounts for, and than its
    /// memory budget allows). Aborts when the system refuses fresh memory (for tests; the
    /// adjoint uses [`PageBuf::try_take`]).
    #[cfg(test)]
    pub fn take(len: usize) -> PageBuf {
        PageBuf::try_take(len).unwrap_or_else(|| PageBuf::zeros(len))
    }

    /// `len` entries, contents unspecified: the thread's spare buffer when it has exactly this
    /// size, fresh zeroed pages otherwise (the spare is released first); None when the system
    /// refuses the fresh memory.
    pub fn try_take(len: usize) -> Option<PageBuf> {
        let spare = SPARE.try_with(|s| s.borrow_mut().take()).ok().flatten();
        match spare {
            Some(mut b) if b.len() == len => {
                b.fresh = false;
                Some(b)
            }
            other => {
                // the spare of another size goes back first: its memory may be what is missing
                drop(other);
                PageBuf::try_zeros(len)
            }
        }
    }

    /// Whether the memory came straight from the system and has not been handed out again as
    /// a spare: its pages are faulted in (and zeroed by the kernel) as they are first written.
    pub fn is_fresh(&self) -> bool {
        self.fresh
    }

    /// Keep `self` as this thread's spare buffer (in place of an earlier one: the last
    /// gradient's size is the likely next one) if it is at most [`KEEP_BYTES`]; release it
    /// otherwise.
    pub fn give_back(self) {
        if self.len == 0 || self.len * std::mem::size_of::<f64>() > KEEP_BYTES {
            return;
        }
        let _ = SPARE.try_with(|s| *s.borrow_mut() = Some(self));
    }

    /// Release this thread's spare buffer (the memory goes back to the system).
    pub fn release_spare() {
        let _ = SPARE.try_with(|s| s.borrow_mut().take());
    }

    /// Whether the memory is a mapping with huge pages asked for (false on the fallback).
    pub fn is_mapped(&self) -> bool {
        match self.mem {
            #[cfg(target_os = "linux")]
            Mem::Mapped { .. } => true,
            Mem::Heap(_) => false,
        }
    }
}

/// Ask for transparent huge pages for the spare capacity of `v` (a large output buffer about
/// to be filled, such as a trajectory): one page fault per 2 MiB instead of per 4 KiB when it
/// is first written. Only whole pages inside the allocation are advised; a hint without effect
/// on contents, and nothing elsewhere than Linux or below 2 MiB.
pub(crate) fn advise_huge_pages(v: &mut Vec<f64>) {
    #[cfg(target_os = "linux")]
    {
        let bytes = v.capacity() * std::mem::size_of::<f64>();
        if bytes < HUGE {
            return;
        }
        let start = v.as_mut_ptr() as usize;
        let page = 4096;
        let lo = start.div_ceil(page) * page;
        let hi = (start + bytes) / page * page;
        if hi > lo {
            // SAFETY: [lo, hi) is a page-aligned range inside the vector's own allocation
            // (rounded inwards); madvise(MADV_HUGEPAGE) changes no contents and no mapping, it
            // only lets the kernel back the range with huge pages.
            unsafe {
                libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = v;
}

#[cfg(target_os = "linux")]
fn map_zeroed(len: usize) -> Option<Mem> {
    let bytes = len.checked_mul(std::mem::size_of::<f64>())?;
    // SAFETY: an anonymous private mapping at an address of the kernel's choosing aliases no
    // existing memory; the result is checked against MAP_FAILED before use.
    let p = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            bytes,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
            -1,
            0,
        )
    };
    if p == libc::MAP_FAILED {
        return None;
    }
    if bytes >= HUGE {
        // SAFETY: [p, p + bytes) is the mapping just made. A hint: failure (no THP support)
        // leaves ordinary pages, which is correct, only slower.
        unsafe {
            libc::madvise(p, bytes, libc::MADV_HUGEPAGE);
        }
    }
    Some(Mem::Mapped {
        ptr: std::ptr::NonNull::new(p as *mut f64)?,
        bytes,
    })
}

impl Drop for PageBuf {
    fn drop(&mut self) {
        #[cfg(target_os = "linux")]
        if let Mem::Mapped { ptr, bytes } = self.mem {
            // SAFETY: the mapping was made by `map_zeroed` with this length and is unmapped
            // once (no slice of it outlives `self`).
            unsafe {
                libc::munmap(ptr.as_ptr() as *mut libc::c_void, bytes);
            }
        }
    }
}

impl Deref for PageBuf {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        self.fence();
        match &self.mem {
            // SAFETY: the mapping holds `len` f64 (zero-initialized by the kernel, page
            // aligned), valid while `self` lives; `&self` forbids writes meanwhile.
            #[cfg(target_os = "linux")]
            Mem::Mapped { ptr, .. } => unsafe {
                std::slice::from_raw_parts(ptr.as_ptr(), self.len)
            },
            Mem::Heap(v) => v,
        }
    }
}

impl DerefMut for PageBuf {
    fn deref_mut(&mut self) -> &mut [f64] {
        self.fence();
        match &mut self.mem {
            // SAFETY: as in `deref`; `&mut self` makes this the only access.
            #[cfg(target_os = "linux")]
            Mem::Mapped { ptr, .. } => unsafe {
                std::slice::from_raw_parts_mut(ptr.as_ptr(), self.len)
            },
            Mem::Heap(v) => v,
        }
    }
}

impl std::fmt::Debug for PageBuf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PageBuf")
            .field("len", &self.len)
            .field("mapped", &self.is_mapped())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_aligned_writable_and_sendable() {
        for n in [0, 1, 5, 1000, (HUGE_TEST / 8) + 3] {
            let mut b = PageBuf::zeros(n);
            assert_eq!(b.len(), n);
            assert!(b.iter().all(|&x| x == 0.0));
            assert_eq!(b.as_ptr() as usize % 32, 0);
            for (i, x) in b.iter_mut().enumerate() {
                *x = i as f64;
            }
            let b = std::thread::spawn(move || b).join().unwrap();
            assert!(b.iter().enumerate().all(|(i, &x)| x == i as f64));
            #[cfg(target_os = "linux")]
            assert_eq!(b.is_mapped(), n > 0);
        }
    }

    const HUGE_TEST: usize = 4 << 20;

    #[test]
    fn streamed_copies_read_back_exactly() {
        let mut b = PageBuf::zeros(64);
        let src =
            crate::simd::AVec::from_slice(&(0..16).map(|i| i as f64 + 0.5).collect::<Vec<_>>());
        b.stream_from(16, &src);
        // unaligned or odd: a plain copy
        b.stream_from(33, &src[..3]);
        assert_eq!(&b[16..32], &src[..]);
        assert_eq!(&b[33..36], &src[..3]);
        assert!(b[..16].iter().chain(&b[36..]).all(|&x| x == 0.0));
        assert_eq!(b[32], 0.0);
    }

    #[test]
    fn a_thread_keeps_one_spare_buffer_up_to_the_cap() {
        PageBuf::release_spare();
        let mut b = PageBuf::take(1000);
        b[3] = 7.0;
        let p = b.as_ptr();
        b.give_back();
        // a request of the same size gets the same memory back, as it was
        let b = PageBuf::take(1000);
        assert_eq!(b.as_ptr(), p);
        assert_eq!(b[3], 7.0);
        assert!(!b.is_fresh());
        b.give_back();
        // a smaller one gets fresh zeros (the spare would hold more than asked for), and the
        // spare is gone
        let small = PageBuf::take(500);
        assert!(small.is_fresh() && small.len() == 500);
        assert!(small.iter().all(|&x| x == 0.0));
        assert!(SPARE.with(|s| s.borrow().is_none()));
        // so does a larger one
        let big = PageBuf::take(2000);
        assert!(big.is_fresh());
        assert_ne!(big.as_ptr(), p);
        assert!(big.iter().all(|&x| x == 0.0));
        // another thread has its own (none)
        let q = big.as_ptr() as usize;
        big.give_back();
        std::thread::spawn(move || {
            let b = PageBuf::take(10);
            assert_ne!(b.as_ptr() as usize, q);
        })
        .join()
        .unwrap();
        // above the cap, nothing is kept
        PageBuf::release_spare();
        let huge = PageBuf::take(KEEP_BYTES / 8 + 1);
        huge.give_back();
        assert!(SPARE.with(|s| s.borrow().is_none()));
    }
}
