//! What a shared library needs to lose nothing when it is unloaded (docs/reliability.md,
//! Memory): a count of its users, and tables built on first use that can be freed when there
//! are none.
//!
//! A library that builds process-wide tables on first use (`OnceLock`, a leaked `Box`) and
//! hands out `&'static` references to them never frees them: while it stays loaded that is
//! one copy, but `dlclose` unmaps the only pointers to them and the next `dlopen` builds them
//! again. A master like fmpy unloads the FMU in every `freeInstance`. [`Resident`] is such a
//! table that can be freed, and [`release_unused`] is the one moment it may be: the library's
//! destructor (run by `dlclose` and by `exit`) calls it.
//!
//! # When a `&'static` from a [`Resident`] is valid
//! Every path that uses the tables holds a [`User`]: an instance holds one from the start of
//! its instantiation until it is dropped (so every call on it, from any thread, runs while one
//! is held). [`release_unused`] runs its function only when the count is zero, and it shuts the
//! door while it runs: a [`User`] asked for meanwhile waits until it is done (and then builds
//! the tables again on first use). So the tables are freed only while nothing can be using
//! them, and a reference taken before cannot be used after.
//!
//! `exit` matters here as much as `dlclose`: it runs the destructor while other threads of the
//! process still run. With an instance alive anywhere nothing is freed (the memory goes with
//! the process); without one, a thread that starts instantiating waits for the release and
//! then builds the tables again.

#![allow(unsafe_code)]

use std::ptr;
use std::sync::atomic::{AtomicPtr, AtomicUsize, Ordering};

/// The users (live instances and instantiations in progress), and [`CLOSED`] while
/// [`release_unused`] frees the tables.
static USERS: AtomicUsize = AtomicUsize::new(0);
const CLOSED: usize = 1 << (usize::BITS - 1);

/// One user of the library's tables: while any exists, [`release_unused`] frees nothing. Held
/// by an instance for its whole life, and by an instantiation from its first step.
#[derive(Debug)]
pub struct User(());

impl User {
    /// A new user. Waits while [`release_unused`] is freeing the tables (a few microseconds,
    /// only at unload or exit).
    pub fn enter() -> User {
        loop {
            let before = USERS.fetch_add(1, Ordering::Acquire);
            if before & CLOSED == 0 {
                return User(());
            }
            // Closed: take the count back and wait for the release to end. No lock to wait
            // on here: the release happens once per unload (or at exit), so a yield loop
            // that spins only then costs nothing the rest of the time.
            USERS.fetch_sub(1, Ordering::Release);
            while USERS.load(Ordering::Acquire) & CLOSED != 0 {
                std::thread::yield_now();
            }
        }
    }
}

impl Drop for User {
    fn drop(&mut self) {
        USERS.fetch_sub(1, Ordering::Release);
    }
}

/// The number of users (for tests).
pub fn users() -> usize {
    USERS.load(Ordering::Acquire) & !CLOSED
}

/// Runs `release` if the library has no user, with new users held off until it returns, and
/// tells whether it ran. The library's destructor calls it with the function that frees its
/// [`Resident`] tables.
pub fn release_unused(release: impl FnOnce()) -> bool {
    if USERS
        .compare_exchange(0, CLOSED, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        return false;
    }
    // Reopen even if `release` panics (the destructor catches it).
    struct Reopen;
    impl Drop for Reopen {
        fn drop(&mut self) {
            USERS.fetch_and(!CLOSED, Ordering::Release);
        }
    }
    let _reopen = Reopen;
    release();
    true
}

/// A value built on first use and shared as `&'static T`, which [`Resident::release`] frees.
/// Like a `OnceLock<T>` in a `static`, but freeable.
pub struct Resident<T> {
    value: AtomicPtr<T>,
    build: fn() -> T,
}

impl<T> Resident<T> {
    /// A table that `build` makes on first use. `const`, for a `static`.
    pub const fn new(build: fn() -> T) -> Resident<T> {
        Resident {
            value: AtomicPtr::new(ptr::null_mut()),
            build,
        }
    }

    /// The table, built now if this is its first use since the start or the last release.
    /// Two threads that both find it missing both build it, and one copy is dropped: `build`
    /// must give the same value every time (the tables are pure functions of the program).
    ///
    /// The reference is valid until [`Resident::release`], which is only called while no
    /// [`User`] exists (see the module docs): a caller must hold a `User`, or be the only
    /// thread left (tests, a process that never releases).
    pub fn get(&'static self) -> &'static T {
        let p = self.value.load(Ordering::Acquire);
        if !p.is_null() {
            // SAFETY: a non-null pointer here came from `Box::into_raw` below and was
            // published with Release; it is freed only by `release`, whose contract is that
            // no reference handed out is used afterwards.
            return unsafe { &*p };
        }
        let new = Box::into_raw(Box::new((self.build)()));
        match self
            .value
            .compare_exchange(ptr::null_mut(), new, Ordering::AcqRel, Ordering::Acquire)
        {
            // SAFETY: `new` is the Box just leaked and now published; as above.
            Ok(_) => unsafe { &*new },
            Err(existing) => {
                // SAFETY: `new` lost the race and was never published: this is its only owner.
                drop(unsafe { Box::from_raw(new) });
                // SAFETY: `existing` is the published winner; as above.
                unsafe { &*existing }
            }
        }
    }

    /// Frees the table (the next [`Resident::get`] builds it again).
    ///
    /// # Safety
    /// No reference [`Resident::get`] returned may be used after this call, and none may be
    /// in use during it: call it only from [`release_unused`]'s function, which runs while no
    /// [`User`] exists, and only for tables whose users hold one.
    pub unsafe fn release(&self) {
        let p = self.value.swap(ptr::null_mut(), Ordering::AcqRel);
        if !p.is_null() {
            // SAFETY: `p` came from `Box::into_raw` in `get` and was taken out of the cell by
            // the swap, so it is freed once; the caller guarantees no reference to it is used.
            drop(unsafe { Box::from_raw(p) });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;

    // One test touches USERS (a process-wide count): tests of this crate run in parallel.
    #[test]
    fn tables_are_freed_only_without_users_and_rebuilt_after() {
        static BUILDS: AtomicU32 = AtomicU32::new(0);
        static TABLE: Resident<Vec<u32>> = Resident::new(|| {
            BUILDS.fetch_add(1, Ordering::Relaxed);
            (0..100).collect()
        });
        let user = User::enter();
        assert_eq!(TABLE.get()[99], 99);
        assert!(std::ptr::eq(TABLE.get(), TABLE.get()), "built once");
        assert_eq!(BUILDS.load(Ordering::Relaxed), 1);
        // SAFETY: not reached while a user exists (the closure does not run).
        assert!(!release_unused(|| unsafe { TABLE.release() }));
        assert_eq!(TABLE.get()[0], 0);
        drop(user);
        assert_eq!(users(), 0);
        // SAFETY: no user exists and no reference from TABLE.get() is used after this.
        assert!(release_unused(|| unsafe { TABLE.release() }));
        assert!(TABLE.value.load(Ordering::Acquire).is_null(), "freed");
        // A user during a release waits for its end, then the table is built again.
        let (entered, finish) = (AtomicU32::new(0), AtomicU32::new(0));
        std::thread::scope(|s| {
            let ran = release_unused(|| {
                s.spawn(|| {
                    let _u = User::enter();
                    entered.store(1 + finish.load(Ordering::Acquire), Ordering::Release);
                });
                // The thread cannot enter before this returns: finish is set before the door
                // opens, so it records 2 (a thread that got in at once would record 1).
                std::thread::yield_now();
                finish.store(1, Ordering::Release);
            });
            assert!(ran);
        });
        assert_eq!(entered.load(Ordering::Acquire), 2);
        let _user = User::enter();
        assert_eq!(TABLE.get()[50], 50);
        assert_eq!(BUILDS.load(Ordering::Relaxed), 2);
    }
}
