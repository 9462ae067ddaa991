//! Generation-counted handles for objects a C caller names by an opaque pointer (an FMU's
//! instances and saved states): the caller gets a pointer-sized value that encodes a slot of a
//! table and the slot's generation — never an address — and every value it passes back is
//! checked against the table before anything is touched. A freed object's handle, a handle whose
//! slot was reused for a later object, a handle of another table, a random integer and a real
//! pointer to memory that was never an object are all recognised as "no such object" by integer
//! comparisons alone: nothing a caller passes is ever dereferenced. The crate has no `unsafe`.
//!
//! # Encoding
//! On 64-bit targets a handle is `tag << 56 | generation << 24 | index` with a tag byte of
//! `0xF0 | t` (t = 1..=15, one per table): its top byte makes it a non-canonical or kernel
//! address on every 64-bit platform, so it is never the address of anything in the caller's
//! process either (a master that dereferences it faults at once instead of reading some object).
//! 24 bits of index (16 M live objects per table) and 32 bits of generation (4 G reuses of a
//! slot). On 32-bit targets: `t << 28 | generation << 12 | index` (4096 live objects, 64 K
//! reuses). A slot whose generation is exhausted is retired, never reused: a handle is never
//! handed out twice in a process's life.
//!
//! # Concurrency
//! The table is behind one `RwLock`, held only for the lookup itself (a bounds check, a compare
//! and a clone of the stored value, typically an `Arc`): the object is used after the lock is
//! released, so calls on different objects run in parallel and a call that does not return (or
//! calls back into the caller) never blocks the table.

#![forbid(unsafe_code)]

use std::cell::Cell;
use std::ffi::c_void;
use std::num::NonZeroUsize;
use std::sync::{Mutex, MutexGuard, RwLock, RwLockReadGuard, RwLockWriteGuard, TryLockError};

const WIDE: bool = usize::BITS == 64;
/// Bits of the slot index.
const INDEX_BITS: u32 = if WIDE { 24 } else { 12 };
/// Bits of the generation.
const GENERATION_BITS: u32 = if WIDE { 32 } else { 16 };
/// Where the tag starts.
const TAG_SHIFT: u32 = INDEX_BITS + GENERATION_BITS;
const INDEX_MASK: usize = (1 << INDEX_BITS) - 1;
const GENERATION_MAX: u64 = (1 << GENERATION_BITS) - 1;
/// The most slots a table has.
pub const CAPACITY: usize = 1 << INDEX_BITS;

/// An opaque handle: non-null, pointer-sized, never an address.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Handle(NonZeroUsize);

impl Handle {
    /// The raw value (what the C caller holds).
    pub fn raw(self) -> usize {
        self.0.get()
    }

    /// The handle as the opaque pointer the C API hands out: a pointer without provenance,
    /// which nothing may dereference (and nothing here does).
    pub fn as_ptr(self) -> *mut c_void {
        std::ptr::without_provenance_mut(self.0.get())
    }

    /// The slot index (for tests and diagnostics).
    pub fn index(self) -> usize {
        self.0.get() & INDEX_MASK
    }

    /// The slot's generation when the handle was made (for tests and diagnostics).
    pub fn generation(self) -> u64 {
        ((self.0.get() >> INDEX_BITS) as u64) & GENERATION_MAX
    }
}

struct Slot<T> {
    generation: u64,
    value: Option<T>,
}

struct Slots<T> {
    slots: Vec<Slot<T>>,
    /// Indices of empty slots that may be reused, the most recently freed last.
    free: Vec<usize>,
    live: usize,
}

/// A table of live objects of one kind, named by [`Handle`]s. `T` is what a lookup returns, by
/// clone: an `Arc` for a shared object, or a small `Copy` value.
pub struct Registry<T> {
    /// The tag byte (or nibble) in the handle's top bits.
    tag: usize,
    inner: RwLock<Slots<T>>,
}

impl<T: Clone> Registry<T> {
    /// An empty table whose handles carry `tag` (1..=15; distinct tables should use distinct
    /// tags, so that a handle of one is refused by the other). `const`, for a `static`.
    pub const fn new(tag: u8) -> Registry<T> {
        assert!(tag >= 1 && tag <= 15, "a registry tag is 1..=15");
        let tag = if WIDE {
            0xF0 | tag as usize
        } else {
            tag as usize
        };
        Registry {
            tag,
            inner: RwLock::new(Slots {
                slots: Vec::new(),
                free: Vec::new(),
                live: 0,
            }),
        }
    }

    // A panic never happens while the lock is held (only comparisons, clones of the stored
    // value and vector pushes), so a poisoned lock still guards consistent slots.
    fn read(&self) -> RwLockReadGuard<'_, Slots<T>> {
        self.inner.read().unwrap_or_else(|e| e.into_inner())
    }

    fn write(&self) -> RwLockWriteGuard<'_, Slots<T>> {
        self.inner.write().unwrap_or_else(|e| e.into_inner())
    }

    fn encode(&self, index: usize, generation: u64) -> Handle {
        let raw = (self.tag << TAG_SHIFT) | ((generation as usize) << INDEX_BITS) | index;
        Handle(NonZeroUsize::new(raw).expect("the tag is non-zero"))
    }

    /// The slot index and generation a raw value names in this table, if it is shaped like one
    /// of its handles (right tag).
    fn decode(&self, raw: usize) -> Option<(usize, u64)> {
        (raw >> TAG_SHIFT == self.tag).then_some((
            raw & INDEX_MASK,
            ((raw >> INDEX_BITS) as u64) & GENERATION_MAX,
        ))
    }

    /// Stores the value `make` builds from its own handle; `None` when the table is full.
    /// `make` runs under the table's write lock: it must be quick and must not use the table.
    pub fn insert_with(&self, make: impl FnOnce(Handle) -> T) -> Option<Handle> {
        let mut s = self.write();
        let index = match s.free.pop() {
            Some(i) => i,
            None if s.slots.len() < CAPACITY => {
                s.slots.push(Slot {
                    generation: 0,
                    value: None,
                });
                s.slots.len() - 1
            }
            None => return None,
        };
        let handle = self.encode(index, s.slots[index].generation);
        s.slots[index].value = Some(make(handle));
        s.live += 1;
        Some(handle)
    }

    /// Stores `value`; `None` when the table is full.
    pub fn insert(&self, value: T) -> Option<Handle> {
        self.insert_with(|_| value)
    }

    /// The value a live handle names; `None` for anything else (freed, reused slot, another
    /// table's handle, any other integer). Only integers are compared.
    #[inline]
    pub fn get(&self, raw: usize) -> Option<T> {
        let (index, generation) = self.decode(raw)?;
        let s = self.read();
        let slot = s.slots.get(index)?;
        if slot.generation == generation {
            slot.value.clone()
        } else {
            None
        }
    }

    /// [`Registry::get`] for the handle a pointer carries (its address, never dereferenced).
    #[inline]
    pub fn get_ptr(&self, ptr: *const c_void) -> Option<T> {
        self.get(ptr.addr())
    }

    /// Whether `raw` is a live handle of this table.
    pub fn contains(&self, raw: usize) -> bool {
        self.get(raw).is_some()
    }

    /// Removes the object a live handle names and returns it (dropped by the caller, outside
    /// the lock); the handle, and every copy of it, is dead from now on. `None` if it was not
    /// live (a second free is a no-op).
    pub fn remove(&self, raw: usize) -> Option<T> {
        let (index, generation) = self.decode(raw)?;
        let mut s = self.write();
        let slot = s.slots.get_mut(index)?;
        if slot.generation != generation || slot.value.is_none() {
            return None;
        }
        let value = slot.value.take();
        slot.generation += 1;
        // An exhausted slot is retired: its last handle stays dead for ever.
        let reusable = slot.generation <= GENERATION_MAX;
        s.live -= 1;
        if reusable {
            s.free.push(index);
        }
        value
    }

    /// The number of live objects.
    pub fn len(&self) -> usize {
        self.read().live
    }

    /// Whether no object is live.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_handle_is_live_until_removed_and_never_again() {
        let r: Registry<u32> = Registry::new(1);
        let a = r.insert(10).unwrap();
        assert_eq!(r.get(a.raw()), Some(10));
        assert_eq!(r.remove(a.raw()), Some(10));
        assert_eq!(r.get(a.raw()), None);
        assert_eq!(r.remove(a.raw()), None, "a second remove is a no-op");
        // The slot is reused with the next generation: the old handle stays dead.
        let b = r.insert(20).unwrap();
        assert_eq!(b.index(), a.index());
        assert_eq!(b.generation(), a.generation() + 1);
        assert_ne!(a, b);
        assert_eq!(r.get(a.raw()), None);
        assert_eq!(r.remove(a.raw()), None);
        assert_eq!(r.get(b.raw()), Some(20));
        assert_eq!(r.len(), 1);
    }

    #[test]
    fn handles_are_never_addresses_and_carry_their_table() {
        let r: Registry<u8> = Registry::new(2);
        let other: Registry<u8> = Registry::new(3);
        let h = r.insert(1).unwrap();
        let g = other.insert(1).unwrap();
        assert_eq!(h.index(), g.index());
        assert_eq!(h.generation(), g.generation());
        assert_eq!(other.get(h.raw()), None);
        assert_eq!(r.get(g.raw()), None);
        if WIDE {
            // Top byte 0xF2: above every user-space address of every 64-bit OS.
            assert_eq!(h.raw() >> 56, 0xF2);
            let boxed = Box::new([0u64; 4]);
            assert_eq!(r.get(std::ptr::from_ref(&*boxed).addr()), None);
        }
        assert!(!h.as_ptr().is_null());
        assert_eq!(r.get_ptr(h.as_ptr()), Some(1));
        for raw in [0, 1, usize::MAX, h.raw() + 1, h.raw() ^ (1 << INDEX_BITS)] {
            assert_eq!(r.get(raw), None, "{raw:#x}");
        }
    }

    #[test]
    fn an_exhausted_slot_is_retired() {
        let r: Registry<u8> = Registry::new(4);
        let h = r.insert(1).unwrap();
        {
            let mut s = r.write();
            s.slots[0].generation = GENERATION_MAX;
        }
        // The handle no longer matches its slot's generation; make one that does.
        let last = r.encode(0, GENERATION_MAX);
        assert_eq!(r.get(h.raw()), None);
        assert_eq!(r.remove(last.raw()), Some(1));
        let next = r.insert(2).unwrap();
        assert_ne!(next.index(), 0, "the exhausted slot is not reused");
        assert_eq!(r.get(last.raw()), None);
    }

    #[test]
    fn a_full_table_refuses_inserts() {
        let r: Registry<()> = Registry::new(5);
        {
            let mut s = r.write();
            s.slots.resize_with(CAPACITY - 1, || Slot {
                generation: 0,
                value: Some(()),
            });
        }
        let last = r.insert(()).unwrap();
        assert_eq!(last.index(), CAPACITY - 1);
        assert!(r.insert(()).is_none());
        r.remove(last.raw());
        assert!(r.insert(()).is_some());
    }

    #[test]
    fn lookups_on_many_threads_see_only_their_own_objects() {
        static R: Registry<Arc<u64>> = Registry::new(6);
        let handles: Vec<Handle> = (0..64).map(|i| R.insert(Arc::new(i)).unwrap()).collect();
        std::thread::scope(|s| {
            for t in 0..8 {
                let handles = &handles;
                s.spawn(move || {
                    for _ in 0..1000 {
                        for (i, h) in handles.iter().enumerate().skip(t).step_by(8) {
                            assert_eq!(*R.get(h.raw()).unwrap(), i as u64);
                        }
                    }
                });
            }
        });
        for h in &handles {
            R.remove(h.raw());
        }
        assert!(R.is_empty());
    }
}

thread_local! {
    /// Set while this thread reports a busy object: a report that calls back into a busy
    /// object (a master's logger calling the FMU from the message) is not reported again, so
    /// the recursion ends.
    static REPORTING_BUSY: Cell<bool> = const { Cell::new(false) };
}

/// The object's lock, or None while another call holds it (a concurrent call from another
/// thread, or a re-entrant one from a callback of this thread), after `report` has told the
/// caller so — once: a `report` that runs into a busy object again gets None silently. A
/// poisoned lock is taken as it is: the layers catch panics inside the lock, so nothing was
/// left half-done.
pub fn lock_or_report<T>(m: &Mutex<T>, report: impl FnOnce()) -> Option<MutexGuard<'_, T>> {
    match m.try_lock() {
        Ok(guard) => Some(guard),
        Err(TryLockError::Poisoned(p)) => Some(p.into_inner()),
        Err(TryLockError::WouldBlock) => {
            REPORTING_BUSY.with(|busy| {
                if !busy.replace(true) {
                    report();
                    busy.set(false);
                }
            });
            None
        }
    }
}
