//! Generation-counted handles for objects a C caller names by an opaque pointer (an FMU's
//! instances and saved states): the caller gets a pointer-sized value that encodes a slot of a
//! table and the slot's generation — never an address — and every value it passes back is
//! checked against the table before anything is touched. A freed object's handle, a handle whose
//! slot was reused for a later object, a handle of another table, a handle of another loaded
//! copy of the same library, a random integer and a real pointer to memory that was never an
//! object are all recognised as "no such object" by integer comparisons alone: nothing a caller
//! passes is ever dereferenced. Only [`unload`] has `unsafe` (freeing what a library built for
//! itself when it is unloaded).
//!
//! # Encoding
//! On 64-bit targets a handle is `tag << 56 | salt << 40 | generation << 20 | index` with a tag
//! byte of `0xF0 | t` (t = 1..=15, one per table): its top byte makes it a non-canonical or
//! kernel address on every 64-bit platform, so it is never the address of anything in the
//! caller's process either (a master that dereferences it faults at once instead of reading
//! some object). 20 bits of index (1 M live objects per table), 20 bits of generation (1 M
//! reuses of a slot) and a 16-bit salt. On 32-bit targets: `t << 28 | salt << 24 | generation
//! << 12 | index` (4096 live objects, 4096 reuses, a 4-bit salt). A slot whose generation is
//! exhausted is retired, never reused: a handle is never handed out twice by one table.
//!
//! # Salt
//! Each table draws a random salt when it makes its first handle (std's per-process random
//! hash keys over the table's own address): two copies of the library loaded into one process
//! (an FMU extracted twice) have two tables each with their own statics, and a handle of one
//! copy given to the other has the wrong salt and is refused like a random integer, instead of
//! naming the other copy's object in the same slot. The salt is drawn again when a table is
//! [released](Registry::release), so a handle that survives an unload and reload of the library
//! at the same address is refused too. Two salts are equal with probability 2^-16 (1 in 65,536;
//! 2^-4 on 32-bit targets): the salt makes mixing copies fail in all but that fraction of
//! loads, it is not a guarantee. Nothing shared between the copies could make it one without a
//! process-wide name both copies agree on.
//!
//! # Concurrency
//! The table is behind one `RwLock`, held only for the lookup itself (a bounds check, a compare
//! and a clone of the stored value, typically an `Arc`): the object is used after the lock is
//! released, so calls on different objects run in parallel and a call that does not return (or
//! calls back into the caller) never blocks the table.

#![deny(unsafe_code)]

pub mod unload;

use std::cell::Cell;
use std::ffi::c_void;
use std::hash::BuildHasher;
use std::num::NonZeroUsize;
use std::sync::{Mutex, MutexGuard, RwLock, RwLockReadGuard, RwLockWriteGuard, TryLockError};

const WIDE: bool = usize::BITS == 64;
/// Bits of the slot index.
const INDEX_BITS: u32 = if WIDE { 20 } else { 12 };
/// Bits of the generation.
const GENERATION_BITS: u32 = if WIDE { 20 } else { 12 };
/// Bits of the per-load salt.
const SALT_BITS: u32 = if WIDE { 16 } else { 4 };
/// Where the salt starts.
const SALT_SHIFT: u32 = INDEX_BITS + GENERATION_BITS;
/// Where the tag starts.
const TAG_SHIFT: u32 = SALT_SHIFT + SALT_BITS;
const INDEX_MASK: usize = (1 << INDEX_BITS) - 1;
const GENERATION_MAX: u64 = (1 << GENERATION_BITS) - 1;
const SALT_MASK: usize = (1 << SALT_BITS) - 1;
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
    /// The salt of this table's handles (drawn with the first slot; see the crate docs).
    salt: usize,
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
                salt: 0,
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

    fn encode(&self, salt: usize, index: usize, generation: u64) -> Handle {
        let raw = (self.tag << TAG_SHIFT)
            | (salt << SALT_SHIFT)
            | ((generation as usize) << INDEX_BITS)
            | index;
        Handle(NonZeroUsize::new(raw).expect("the tag is non-zero"))
    }

    /// The salt, the slot index and the generation a raw value names, if it has this table's
    /// tag (the salt is compared under the lock, where it lives).
    fn decode(&self, raw: usize) -> Option<(usize, usize, u64)> {
        (raw >> TAG_SHIFT == self.tag).then_some((
            (raw >> SALT_SHIFT) & SALT_MASK,
            raw & INDEX_MASK,
            ((raw >> INDEX_BITS) as u64) & GENERATION_MAX,
        ))
    }

    /// A new random salt for this table: std's random hash keys, drawn per process and per
    /// loaded copy of std (each copy of the library has its own), over the table's address.
    fn draw_salt(&self) -> usize {
        let random = std::hash::RandomState::new().hash_one(std::ptr::from_ref(self).addr());
        random as usize & SALT_MASK
    }

    /// Stores the value `make` builds from its own handle; `None` when the table is full.
    /// `make` runs under the table's write lock: it must be quick and must not use the table.
    pub fn insert_with(&self, make: impl FnOnce(Handle) -> T) -> Option<Handle> {
        let mut s = self.write();
        if s.slots.is_empty() {
            // A fresh or released table: a new salt, never the one before (a released
            // table's old handles name slots that exist again from now on).
            let salt = self.draw_salt();
            s.salt = if salt == s.salt {
                (salt + 1) & SALT_MASK
            } else {
                salt
            };
        }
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
        let handle = self.encode(s.salt, index, s.slots[index].generation);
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
        let (salt, index, generation) = self.decode(raw)?;
        let s = self.read();
        if salt != s.salt {
            return None;
        }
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
        let (salt, index, generation) = self.decode(raw)?;
        let mut s = self.write();
        if salt != s.salt {
            return None;
        }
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

    /// Frees the table's memory if no object is live, and returns whether it did: the slot
    /// vectors go (a library being unloaded must not leave them behind: docs/reliability.md,
    /// Memory), and the next insert starts a new table with a new salt, so no handle made
    /// before is accepted after. Safe at any time: it runs under the write lock, like inserts.
    pub fn release(&self) -> bool {
        let mut s = self.write();
        if s.live != 0 {
            return false;
        }
        // Vec::new() does not allocate; the old vectors are dropped here, under the lock.
        s.slots = Vec::new();
        s.free = Vec::new();
        true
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
    fn a_handle_of_another_copy_is_refused() {
        // Two tables with the same tag are what two loaded copies of one library have.
        let a: Registry<u8> = Registry::new(7);
        let b: Registry<u8> = Registry::new(7);
        let ha = a.insert(1).unwrap();
        b.insert(2).unwrap();
        // Their salts are random; make them differ, as they do in all but 1 in 2^16 loads.
        let salt_a = a.read().salt;
        b.write().salt = salt_a ^ 1;
        let hb = b.encode(salt_a ^ 1, 0, 0);
        assert_eq!((ha.index(), ha.generation()), (hb.index(), hb.generation()));
        assert_eq!(b.get(ha.raw()), None);
        assert_eq!(a.get(hb.raw()), None);
        assert_eq!(
            b.remove(ha.raw()),
            None,
            "another copy's handle frees nothing"
        );
        assert_eq!(b.get(hb.raw()), Some(2));
        assert_eq!(a.get(ha.raw()), Some(1));
    }

    #[test]
    fn salts_are_drawn_at_random() {
        let tables: Vec<Registry<u8>> = (0..1000).map(|_| Registry::new(8)).collect();
        let salts: std::collections::HashSet<usize> = tables
            .iter()
            .map(|t| {
                t.insert(0).unwrap();
                t.read().salt
            })
            .collect();
        // 1000 draws of 16 bits: about 992 distinct values; a fixed or address-only salt
        // (tables 1 byte apart in one Vec) would give far fewer or a pattern of the address.
        let expected = if WIDE { 900 } else { 16 };
        assert!(salts.len() >= expected, "{} distinct salts", salts.len());
    }

    #[test]
    fn a_released_table_frees_its_slots_and_refuses_old_handles() {
        let r: Registry<Arc<u8>> = Registry::new(9);
        let h = r.insert(Arc::new(1)).unwrap();
        assert!(!r.release(), "a live object keeps the table");
        assert_eq!(r.get(h.raw()).as_deref(), Some(&1));
        r.remove(h.raw());
        let old_salt = r.read().salt;
        assert!(r.release());
        assert_eq!(r.read().slots.capacity(), 0);
        assert_eq!(r.read().free.capacity(), 0);
        // The same slot and generation again, under a new salt.
        let g = r.insert(Arc::new(2)).unwrap();
        assert_eq!((g.index(), g.generation()), (h.index(), h.generation()));
        assert_ne!(r.read().salt, old_salt);
        assert_eq!(r.get(h.raw()), None);
        assert_eq!(r.get(g.raw()).as_deref(), Some(&2));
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
        let salt = r.read().salt;
        let last = r.encode(salt, 0, GENERATION_MAX);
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

/// What `lock_or_report`'s report tells the master when `function` met a busy instance (FMI 2
/// and 3 alike).
pub fn busy(function: &str) -> String {
    format!(
        "{function}: the instance is busy with another call (a concurrent call, or a callback \
         calling back into it); FMI allows one call at a time per instance"
    )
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
