//! A global allocator that aborts on any single request over [`LIMIT`] bytes, so that the
//! fuzzers find allocation blow-ups (a huge `Vec::with_capacity`, a zeroed buffer that would
//! never be touched) without AddressSanitizer: libFuzzer's `-malloc_limit_mb` needs a sanitizer's
//! malloc hooks, and `-rss_limit_mb` only sees memory that is touched. Keep it equal to
//! `-malloc_limit_mb` in run.sh.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;

/// The largest single allocation allowed (2048 MiB).
pub const LIMIT: usize = 2048 << 20;

pub struct Limited;

fn refuse(size: usize) -> ! {
    let _ = writeln!(
        std::io::stderr(),
        "==limit_alloc== a single allocation of {size} bytes is over the limit of {LIMIT} bytes"
    );
    std::process::abort()
}

unsafe impl GlobalAlloc for Limited {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > LIMIT {
            refuse(layout.size());
        }
        System.alloc(layout)
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > LIMIT {
            refuse(layout.size());
        }
        System.alloc_zeroed(layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > LIMIT {
            refuse(new_size);
        }
        System.realloc(ptr, layout, new_size)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Limited = Limited;
