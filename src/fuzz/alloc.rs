//! Per-input allocation accounting for the fuzz harness: a global allocator that counts the bytes each
//! thread holds, so that the harness can measure the peak of every input and fail an input that goes past
//! its bound. The allocator is only counted where a binary installs it:
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: knowdemo::fuzz::CountingAlloc = knowdemo::fuzz::CountingAlloc;
//! ```
//!
//! (`examples/fuzz.rs` and `tests/fuzz_smoke.rs` do). Without it [`installed`] is false and no peak is
//! measured. Memory freed by another thread than the one that allocated it is credited to the freeing
//! thread; the harness only compares a worker's holdings before and during one input, so that drift
//! cancels out.
//!
//! When the system allocator itself fails (the run's address-space limit in `scripts/fuzz`), the process
//! aborts as Rust does, after the allocator has written which input of which reader asked for how much,
//! so that the input can be regenerated (`scripts/fuzz --save-input READER INDEX`).

#![allow(
    unsafe_code,
    reason = "a global allocator implements the unsafe GlobalAlloc trait over System, and writes a message without allocating"
)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The counting allocator (a unit struct over [`System`]).
pub struct CountingAlloc;

thread_local! {
    /// Bytes this thread holds (allocated minus freed here).
    static LIVE: Cell<isize> = const { Cell::new(0) };
    /// The most `LIVE` has been since [`reset_peak`].
    static PEAK: Cell<isize> = const { Cell::new(0) };
    /// The input this thread runs, for the message of a failed allocation: (reader name, index).
    static INPUT: Cell<Option<(&'static str, u64)>> = const { Cell::new(None) };
}

fn charge(bytes: isize) {
    // `try_with`: a thread's locals can be gone while it frees its last buffers.
    let _ = LIVE.try_with(|live| {
        let now = live.get().saturating_add(bytes);
        live.set(now);
        let _ = PEAK.try_with(|peak| {
            if now > peak.get() {
                peak.set(now);
            }
        });
    });
}

/// Writes `parts` to stderr without allocating.
fn write_stderr(parts: &[&[u8]]) {
    for p in parts {
        // SAFETY: writing a valid buffer of its own length to file descriptor 2.
        let _ = unsafe { libc::write(2, p.as_ptr().cast(), p.len()) };
    }
}

/// `n` in decimal, in `buf`, without allocating.
fn decimal(mut n: u64, buf: &mut [u8; 20]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    &buf[i..]
}

fn report_failure(size: usize) {
    let input = INPUT.try_with(Cell::get).ok().flatten();
    let mut a = [0u8; 20];
    let mut b = [0u8; 20];
    let mut c = [0u8; 20];
    match input {
        Some((reader, index)) => write_stderr(&[
            b"fuzz: input ",
            decimal(index, &mut a),
            b" of reader ",
            reader.as_bytes(),
            b" asked for ",
            decimal(size as u64, &mut b),
            b" bytes and the allocation failed; regenerate it with scripts/fuzz --save-input ",
            reader.as_bytes(),
            b" ",
            decimal(index, &mut c),
            b" (and the run's --seed)\n",
        ]),
        None => write_stderr(&[
            b"fuzz: an allocation of ",
            decimal(size as u64, &mut b),
            b" bytes failed outside any input\n",
        ]),
    }
}

// SAFETY: every call is forwarded to `System` with the caller's layout; the counters are thread-local
// cells that never allocate.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract, which `System` shares.
        let p = unsafe { System.alloc(layout) };
        if p.is_null() {
            report_failure(layout.size());
        } else {
            charge(layout.size() as isize);
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as for `alloc`.
        let p = unsafe { System.alloc_zeroed(layout) };
        if p.is_null() {
            report_failure(layout.size());
        } else {
            charge(layout.size() as isize);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` with `layout` (every allocation goes through here).
        unsafe { System.dealloc(ptr, layout) };
        charge(-(layout.size() as isize));
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as for `dealloc`, and the caller upholds `realloc`'s contract.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if p.is_null() {
            report_failure(new_size);
        } else {
            charge(new_size as isize - layout.size() as isize);
        }
        p
    }
}

/// Whether the process's global allocator is [`CountingAlloc`]: an allocation here shows in the
/// thread's holdings only then.
pub fn installed() -> bool {
    let before = LIVE.try_with(Cell::get).unwrap_or(0);
    let probe: Vec<u8> = Vec::with_capacity(64);
    let after = LIVE.try_with(Cell::get).unwrap_or(0);
    drop(std::hint::black_box(probe));
    after > before
}

/// Starts a new peak for this thread at its current holdings, for input `index` of `reader`; returns
/// the holdings.
pub(crate) fn start_input(reader: &'static str, index: u64) -> isize {
    let _ = INPUT.try_with(|i| i.set(Some((reader, index))));
    let live = LIVE.try_with(Cell::get).unwrap_or(0);
    let _ = PEAK.try_with(|p| p.set(live));
    live
}

/// The most this thread held above `start` since [`start_input`], in bytes.
pub(crate) fn peak_since(start: isize) -> u64 {
    let _ = INPUT.try_with(|i| i.set(None));
    let peak = PEAK.try_with(Cell::get).unwrap_or(start);
    peak.saturating_sub(start).max(0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimals_are_written_without_allocating() {
        let mut buf = [0u8; 20];
        assert_eq!(decimal(0, &mut buf), b"0");
        assert_eq!(decimal(1234567, &mut buf), b"1234567");
        assert_eq!(decimal(u64::MAX, &mut buf), b"18446744073709551615");
    }
}
