// Linked into every binary of a -DTOPOMAP_SANITIZE=thread build only
// (CMakeLists.txt), with -Wl,--wrap for each function below.
//
// Debian's libabsl is not built with ThreadSanitizer, so absl::Mutex's lock
// and unlock run uninstrumented inside the shared library: TSan sees no
// synchronisation at all, and reports every access that an absl::Mutex
// orders between two threads as a data race (the first TSan run reported
// SqliteStore's statement cache, read and written only under
// SqliteStore::mu_). An instrumented absl would call TSan's mutex
// annotations from inside Lock() and Unlock(); these wrappers make the same
// calls around the library's functions, so TSan knows the mutex as a mutex:
// races on data it does not guard, lock-order inversions and unlocks by a
// non-owner are still reported.
//
// The names are Debian's (absl's inline namespace `debian3`). Only the
// functions our code calls are wrapped (`nm -u` of the core and storage
// objects: Lock, Unlock, the destructor); the reader and try variants are
// here for the code that calls them.
#include <sanitizer/tsan_interface.h>

extern "C" {
void __real__ZN4absl7debian35Mutex4LockEv(void* mu);
void __real__ZN4absl7debian35Mutex6UnlockEv(void* mu);
void __real__ZN4absl7debian35Mutex10ReaderLockEv(void* mu);
void __real__ZN4absl7debian35Mutex12ReaderUnlockEv(void* mu);
bool __real__ZN4absl7debian35Mutex7TryLockEv(void* mu);
void __real__ZN4absl7debian35MutexD1Ev(void* mu);

// absl::Mutex::Lock()
void __wrap__ZN4absl7debian35Mutex4LockEv(void* mu) {
  __tsan_mutex_pre_lock(mu, 0);
  __real__ZN4absl7debian35Mutex4LockEv(mu);
  __tsan_mutex_post_lock(mu, 0, 0);
}

// absl::Mutex::Unlock()
void __wrap__ZN4absl7debian35Mutex6UnlockEv(void* mu) {
  __tsan_mutex_pre_unlock(mu, 0);
  __real__ZN4absl7debian35Mutex6UnlockEv(mu);
  __tsan_mutex_post_unlock(mu, 0);
}

// absl::Mutex::ReaderLock()
void __wrap__ZN4absl7debian35Mutex10ReaderLockEv(void* mu) {
  __tsan_mutex_pre_lock(mu, __tsan_mutex_read_lock);
  __real__ZN4absl7debian35Mutex10ReaderLockEv(mu);
  __tsan_mutex_post_lock(mu, __tsan_mutex_read_lock, 0);
}

// absl::Mutex::ReaderUnlock()
void __wrap__ZN4absl7debian35Mutex12ReaderUnlockEv(void* mu) {
  __tsan_mutex_pre_unlock(mu, __tsan_mutex_read_lock);
  __real__ZN4absl7debian35Mutex12ReaderUnlockEv(mu);
  __tsan_mutex_post_unlock(mu, __tsan_mutex_read_lock);
}

// absl::Mutex::TryLock()
bool __wrap__ZN4absl7debian35Mutex7TryLockEv(void* mu) {
  __tsan_mutex_pre_lock(mu, __tsan_mutex_try_lock);
  const bool locked = __real__ZN4absl7debian35Mutex7TryLockEv(mu);
  __tsan_mutex_post_lock(
      mu, __tsan_mutex_try_lock | (locked ? 0 : __tsan_mutex_try_lock_failed),
      0);
  return locked;
}

// absl::Mutex::~Mutex(): TSan forgets the mutex, so that the memory can
// hold another one.
void __wrap__ZN4absl7debian35MutexD1Ev(void* mu) {
  __tsan_mutex_destroy(mu, 0);
  __real__ZN4absl7debian35MutexD1Ev(mu);
}
}
